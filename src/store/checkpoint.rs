//! Bit-exact encoding of a continuation checkpoint and of f64 arrays: little-endian IEEE 754
//! words, so that a resumed branch starts from exactly the stored state.

use crate::nnm::{Checkpoint, PreconditionerBase, SkippedTongue, Translations};

/// the current layout, with a start velocity or without (`nv = 0`), the skipped tongue and
/// the period's trend
const MAGIC: &[u8; 4] = b"LNCA";
/// `LNCA` with the matrix-free solver's preconditioner orbit ([`Checkpoint::preconditioner`])
const MAGIC_PRECONDITIONED: &[u8; 4] = b"LNCB";
/// `LNCA` and `LNCB` before the period's trend was recorded (read as `period_trend = 0`)
const MAGIC_UNTRENDED: &[u8; 4] = b"LNC8";
const MAGIC_PRECONDITIONED_UNTRENDED: &[u8; 4] = b"LNC9";
/// `LNC8` before the skipped tongue was recorded (read as `skipped = None`); `LNC7` is the
/// layout of a moving start (`nv u32` after `nt`), `LNC6` of one from rest (no `nv`)
const MAGIC_UNNAMED: &[u8; 4] = b"LNC6";
const MAGIC_MOVING_UNNAMED: &[u8; 4] = b"LNC7";
/// `LNC6` and `LNC7` before SE(3) configurations held motions from the reference (read as
/// [`Translations::PlanarFromReference`])
const MAGIC_PLANAR: &[u8; 4] = b"LNC4";
const MAGIC_MOVING_PLANAR: &[u8; 4] = b"LNC5";
/// `LNC4` and `LNC5` before SE(2) configurations held translations from the reference
/// (read as [`Translations::Absolute`])
const MAGIC_ABSOLUTE: &[u8; 4] = b"LNC2";
const MAGIC_MOVING_ABSOLUTE: &[u8; 4] = b"LNC3";
/// checkpoints written before `tongue_share` existed (read as `tongue_share = 0`; absolute)
const MAGIC_V1: &[u8; 4] = b"LNC1";

pub fn f64s_to_bytes(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

pub fn bytes_to_f64s(b: &[u8]) -> Result<Vec<f64>, String> {
    if !b.len().is_multiple_of(8) {
        return Err(format!("{} bytes is not a whole number of f64", b.len()));
    }
    Ok(b.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))).collect())
}

/// `LNCA, seq u64, nq u32, nt u32, nv u32, tongue u32, mode u32, harmonic u32, period, step,
/// period_scale, tongue_share, period_trend, q_base[nq], tangent[nt], v_base[nv]`, with
/// `tongue` 0 for none, 1 for an interaction (`mode`, `harmonic`; else both 0), 2 for
/// unresolved harmonics ([`SkippedTongue`]). A checkpoint that names its preconditioner's orbit
/// is `LNCB`: `LNCA` with `np u32` after the tongue words, that orbit's period after the five
/// scalars and its `q_base[np]` last. Still read: `LNC8` and `LNC9`, the same without
/// `period_trend`; `LNC6` (from rest) and `LNC7` (moving, `nv` after `nt`), which also lack
/// the three tongue words; `LNC4` and `LNC5`, those layouts with absolute SE(3) frames in
/// `q_base`, `LNC2` and `LNC3` with absolute translations too ([`Translations`]); `LNC1`,
/// `LNC2` without `tongue_share`. A checkpoint in an older translation layout is written in it.
pub fn encode(cp: &Checkpoint) -> Vec<u8> {
    let moving = !cp.v_base.is_empty();
    let current = cp.translations == Translations::AsModel;
    let pre = cp.preconditioner.as_ref().filter(|_| current);
    let mut out = Vec::with_capacity(4 + 36 + 8 * (4 + cp.q_base.len() + cp.tangent.len() + cp.v_base.len()));
    out.extend_from_slice(match (moving, cp.translations) {
        (_, Translations::AsModel) if pre.is_some() => MAGIC_PRECONDITIONED,
        (_, Translations::AsModel) => MAGIC,
        (false, Translations::PlanarFromReference) => MAGIC_PLANAR,
        (true, Translations::PlanarFromReference) => MAGIC_MOVING_PLANAR,
        (false, Translations::Absolute) => MAGIC_ABSOLUTE,
        (true, Translations::Absolute) => MAGIC_MOVING_ABSOLUTE,
    });
    out.extend_from_slice(&cp.seq.to_le_bytes());
    out.extend_from_slice(&(cp.q_base.len() as u32).to_le_bytes());
    out.extend_from_slice(&(cp.tangent.len() as u32).to_le_bytes());
    if moving || current {
        out.extend_from_slice(&(cp.v_base.len() as u32).to_le_bytes());
    }
    if current {
        let words = match cp.skipped {
            None => [0, 0, 0],
            Some(SkippedTongue::Interaction { mode, harmonic }) => [1, mode, harmonic],
            Some(SkippedTongue::Unresolved) => [2, 0, 0],
        };
        for w in words {
            out.extend_from_slice(&w.to_le_bytes());
        }
    }
    if let Some(p) = pre {
        out.extend_from_slice(&(p.q_base.len() as u32).to_le_bytes());
    }
    for x in [cp.period_s, cp.step, cp.period_scale_s, cp.tongue_share] {
        out.extend_from_slice(&x.to_le_bytes());
    }
    if current {
        out.extend_from_slice(&cp.period_trend.to_le_bytes());
    }
    if let Some(p) = pre {
        out.extend_from_slice(&p.period_s.to_le_bytes());
    }
    out.extend(f64s_to_bytes(&cp.q_base));
    out.extend(f64s_to_bytes(&cp.tangent));
    out.extend(f64s_to_bytes(&cp.v_base));
    if let Some(p) = pre {
        out.extend(f64s_to_bytes(&p.q_base));
    }
    out
}

pub fn decode(b: &[u8]) -> Result<Checkpoint, String> {
    if b.len() >= 4 && [MAGIC, MAGIC_PRECONDITIONED, MAGIC_UNTRENDED, MAGIC_PRECONDITIONED_UNTRENDED].iter().any(|m| &b[..4] == *m) {
        return decode_current(b);
    }
    const LAYOUTS: [(&[u8; 4], bool, Translations); 7] = [
        (MAGIC_UNNAMED, false, Translations::AsModel),
        (MAGIC_MOVING_UNNAMED, true, Translations::AsModel),
        (MAGIC_PLANAR, false, Translations::PlanarFromReference),
        (MAGIC_MOVING_PLANAR, true, Translations::PlanarFromReference),
        (MAGIC_ABSOLUTE, false, Translations::Absolute),
        (MAGIC_MOVING_ABSOLUTE, true, Translations::Absolute),
        (MAGIC_V1, false, Translations::Absolute),
    ];
    let Some(&(_, moving, translations)) = LAYOUTS.iter().find(|(m, _, _)| b.len() >= 20 && &b[..4] == *m) else {
        return Err("not a lienm checkpoint".into());
    };
    let scalars = if &b[..4] == MAGIC_V1 { 3 } else { 4 };
    let word = |at: usize| u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes")) as usize;
    let seq = u64::from_le_bytes(b[4..12].try_into().expect("8 bytes"));
    let (nq, nt) = (word(12), word(16));
    let (nv, header) = if moving {
        if b.len() < 24 {
            return Err("not a lienm checkpoint".into());
        }
        (word(20), 24)
    } else {
        (0, 20)
    };
    let f = bytes_to_f64s(&b[header..])?;
    if f.len() != scalars + nq + nt + nv {
        return Err(format!("checkpoint holds {} numbers, header says {}", f.len(), scalars + nq + nt + nv));
    }
    let tongue_share = if scalars == 4 { f[3] } else { 0.0 };
    Ok(assemble(seq, &f, scalars, tongue_share, (nq, nt), None, translations))
}

/// An `LNCA`, `LNCB`, `LNC8` or `LNC9` checkpoint.
fn decode_current(b: &[u8]) -> Result<Checkpoint, String> {
    let preconditioned = &b[..4] == MAGIC_PRECONDITIONED || &b[..4] == MAGIC_PRECONDITIONED_UNTRENDED;
    let trended = &b[..4] == MAGIC || &b[..4] == MAGIC_PRECONDITIONED;
    let header = if preconditioned { 40 } else { 36 };
    if b.len() < header {
        return Err("not a lienm checkpoint".into());
    }
    let word = |at: usize| u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"));
    let seq = u64::from_le_bytes(b[4..12].try_into().expect("8 bytes"));
    let (nq, nt, nv) = (word(12) as usize, word(16) as usize, word(20) as usize);
    let skipped = match (word(24), word(28), word(32)) {
        (0, 0, 0) => None,
        (1, mode, harmonic) => Some(SkippedTongue::Interaction { mode, harmonic }),
        (2, 0, 0) => Some(SkippedTongue::Unresolved),
        (kind, mode, harmonic) => return Err(format!("checkpoint names no skipped tongue ({kind}, {mode}, {harmonic})")),
    };
    let np = if preconditioned { word(36) as usize } else { 0 };
    let scalars = 4 + usize::from(trended) + usize::from(preconditioned);
    let f = bytes_to_f64s(&b[header..])?;
    if f.len() != scalars + nq + nt + nv + np {
        return Err(format!("checkpoint holds {} numbers, header says {}", f.len(), scalars + nq + nt + nv + np));
    }
    let (f, pq) = f.split_at(f.len() - np);
    let mut cp = assemble(seq, f, scalars, f[3], (nq, nt), skipped, Translations::AsModel);
    if trended {
        cp.period_trend = f[4];
    }
    if preconditioned {
        cp.preconditioner = Some(PreconditionerBase { q_base: pq.to_vec(), period_s: f[scalars - 1] });
    }
    Ok(cp)
}

/// A checkpoint from its decoded numbers: `scalars` scalars, then `q_base[nq]`, `tangent[nt]`
/// and the start velocity.
fn assemble(
    seq: u64,
    f: &[f64],
    scalars: usize,
    tongue_share: f64,
    (nq, nt): (usize, usize),
    skipped: Option<SkippedTongue>,
    translations: Translations,
) -> Checkpoint {
    let (q_base, rest) = f[scalars..].split_at(nq);
    let (tangent, v_base) = rest.split_at(nt);
    Checkpoint {
        seq,
        period_s: f[0],
        step: f[1],
        period_scale_s: f[2],
        tongue_share,
        period_trend: 0.0,
        skipped,
        q_base: q_base.to_vec(),
        v_base: v_base.to_vec(),
        tangent: tangent.to_vec(),
        translations,
        preconditioner: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    // arbitrary bit patterns, some near well-known constants: not meant as those constants
    #[allow(clippy::approx_constant, clippy::excessive_precision)]
    fn round_trip_is_bit_exact() {
        let cp = Checkpoint {
            seq: 41,
            q_base: vec![0.1, -0.0, f64::MIN_POSITIVE, 1.0 / 3.0, 6.283185307179586, f64::MAX],
            v_base: Vec::new(),
            period_s: 0.018779887817608785,
            tangent: vec![5e-324, -1e-300, 0.7071067811865476],
            step: 0.123456789012345678,
            period_scale_s: std::f64::consts::PI,
            tongue_share: 0.012345678901234567,
            period_trend: -2.2e-7,
            skipped: Some(SkippedTongue::Interaction { mode: 5, harmonic: 9 }),
            translations: Default::default(),
            preconditioner: None,
        };
        let back = decode(&encode(&cp)).unwrap();
        assert_eq!(back, cp);
        for (a, b) in back.q_base.iter().zip(&cp.q_base) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        assert!(decode(&encode(&cp)[..30]).is_err());
        assert!(decode(b"nope").is_err());
        for skipped in [None, Some(SkippedTongue::Unresolved)] {
            let c = Checkpoint { skipped, ..cp.clone() };
            assert_eq!(decode(&encode(&c)).unwrap(), c);
        }
        // a tongue word that names nothing is refused
        let mut bad = encode(&cp);
        bad[24] = 3;
        assert!(decode(&bad).is_err());
        // a moving start's velocity round-trips too, and its truncation is refused
        let moving = Checkpoint { v_base: vec![-0.0, 1e-310, 2.5, -7.0 / 3.0], ..cp.clone() };
        let bytes = encode(&moving);
        assert_eq!(&bytes[..4], MAGIC);
        let back = decode(&bytes).unwrap();
        assert_eq!(back.v_base.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), moving.v_base.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
        assert_eq!(back, moving);
        assert!(decode(&bytes[..bytes.len() - 8]).is_err());
        assert!(decode(&bytes[..22]).is_err());
        // a matrix-free checkpoint's preconditioner orbit round-trips, bit for bit, from rest
        // and moving
        for c in [cp.clone(), moving.clone()] {
            let pre = Checkpoint { preconditioner: Some(PreconditionerBase { q_base: vec![1e-300, -0.0, 4.5], period_s: 0.0123456789 }), ..c };
            let bytes = encode(&pre);
            assert_eq!(&bytes[..4], MAGIC_PRECONDITIONED);
            assert_eq!(decode(&bytes).unwrap(), pre);
            assert_eq!(decode(&bytes).unwrap().preconditioner.unwrap().q_base[1].to_bits(), (-0.0f64).to_bits());
            assert!(decode(&bytes[..bytes.len() - 8]).is_err());
        }
        // checkpoints written before the period's trend was recorded still read, without it,
        // with their preconditioner's orbit or not
        let untrended = |c: &Checkpoint, magic: &[u8; 4], header: usize| {
            let mut b = encode(c);
            b.drain(header + 32..header + 40);
            b[..4].copy_from_slice(magic);
            b
        };
        let flat = Checkpoint { period_trend: 0.0, ..cp.clone() };
        assert_eq!(decode(&untrended(&cp, MAGIC_UNTRENDED, 36)).unwrap(), flat);
        let pre = Checkpoint { preconditioner: Some(PreconditionerBase { q_base: vec![2.5], period_s: 0.5 }), ..cp.clone() };
        assert_eq!(decode(&untrended(&pre, MAGIC_PRECONDITIONED_UNTRENDED, 40)).unwrap(), Checkpoint { period_trend: 0.0, ..pre });
        // checkpoints written before the skipped tongue was recorded still read, without it
        let mut unnamed = untrended(&cp, MAGIC_UNTRENDED, 36);
        unnamed.drain(20..36);
        unnamed[..4].copy_from_slice(MAGIC_UNNAMED);
        assert_eq!(decode(&unnamed).unwrap(), Checkpoint { skipped: None, ..flat.clone() });
        let mut unnamed = untrended(&moving, MAGIC_UNTRENDED, 36);
        unnamed.drain(24..36);
        unnamed[..4].copy_from_slice(MAGIC_MOVING_UNNAMED);
        assert_eq!(decode(&unnamed).unwrap(), Checkpoint { skipped: None, period_trend: 0.0, ..moving.clone() });
        // a version-1 checkpoint (no tongue share) still reads
        let mut v1 = encode(&Checkpoint { skipped: None, translations: Translations::Absolute, ..cp.clone() });
        v1[..4].copy_from_slice(MAGIC_V1);
        v1.drain(44..52);
        assert_eq!(decode(&v1).unwrap(), Checkpoint { tongue_share: 0.0, skipped: None, translations: Translations::Absolute, ..flat.clone() });
        // the older translation layouts keep their tags both ways
        for c in [cp.clone(), moving] {
            for (layout, tags) in
                [(Translations::Absolute, [MAGIC_ABSOLUTE, MAGIC_MOVING_ABSOLUTE]), (Translations::PlanarFromReference, [MAGIC_PLANAR, MAGIC_MOVING_PLANAR])]
            {
                let old = Checkpoint { translations: layout, skipped: None, period_trend: 0.0, ..c.clone() };
                let bytes = encode(&old);
                assert_eq!(&bytes[..4], tags[usize::from(!old.v_base.is_empty())]);
                assert_eq!(decode(&bytes).unwrap(), old);
            }
        }
    }
}
