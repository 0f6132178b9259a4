//! Bit-exact encoding of a continuation checkpoint and of f64 arrays: little-endian IEEE 754
//! words, so that a resumed branch starts from exactly the stored state.

use crate::nnm::Checkpoint;

const MAGIC: &[u8; 4] = b"LNC2";
/// checkpoints written before `tongue_share` existed (read as `tongue_share = 0`)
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

/// `MAGIC, seq u64, nq u32, nt u32, period, step, period_scale, tongue_share, q_base[nq],
/// tangent[nt]` (`LNC1`, still read, has no `tongue_share`).
pub fn encode(cp: &Checkpoint) -> Vec<u8> {
    let mut out = Vec::with_capacity(4 + 16 + 8 * (4 + cp.q_base.len() + cp.tangent.len()));
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&cp.seq.to_le_bytes());
    out.extend_from_slice(&(cp.q_base.len() as u32).to_le_bytes());
    out.extend_from_slice(&(cp.tangent.len() as u32).to_le_bytes());
    for x in [cp.period_s, cp.step, cp.period_scale_s, cp.tongue_share] {
        out.extend_from_slice(&x.to_le_bytes());
    }
    out.extend(f64s_to_bytes(&cp.q_base));
    out.extend(f64s_to_bytes(&cp.tangent));
    out
}

pub fn decode(b: &[u8]) -> Result<Checkpoint, String> {
    if b.len() < 20 || (&b[..4] != MAGIC && &b[..4] != MAGIC_V1) {
        return Err("not a lienm checkpoint".into());
    }
    let scalars = if &b[..4] == MAGIC { 4 } else { 3 };
    let seq = u64::from_le_bytes(b[4..12].try_into().expect("8 bytes"));
    let nq = u32::from_le_bytes(b[12..16].try_into().expect("4 bytes")) as usize;
    let nt = u32::from_le_bytes(b[16..20].try_into().expect("4 bytes")) as usize;
    let f = bytes_to_f64s(&b[20..])?;
    if f.len() != scalars + nq + nt {
        return Err(format!("checkpoint holds {} numbers, header says {}", f.len(), scalars + nq + nt));
    }
    let tongue_share = if scalars == 4 { f[3] } else { 0.0 };
    let (q_base, tangent) = f[scalars..].split_at(nq);
    Ok(Checkpoint { seq, period_s: f[0], step: f[1], period_scale_s: f[2], tongue_share, q_base: q_base.to_vec(), tangent: tangent.to_vec() })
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
            period_s: 0.018779887817608785,
            tangent: vec![5e-324, -1e-300, 0.7071067811865476],
            step: 0.123456789012345678,
            period_scale_s: std::f64::consts::PI,
            tongue_share: 0.012345678901234567,
        };
        let back = decode(&encode(&cp)).unwrap();
        assert_eq!(back, cp);
        for (a, b) in back.q_base.iter().zip(&cp.q_base) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        assert!(decode(&encode(&cp)[..30]).is_err());
        // a version-1 checkpoint (no tongue share) still reads
        let mut v1 = encode(&cp);
        v1[..4].copy_from_slice(MAGIC_V1);
        v1.drain(44..52);
        assert_eq!(decode(&v1).unwrap(), Checkpoint { tongue_share: 0.0, ..cp.clone() });
        assert!(decode(b"nope").is_err());
    }
}
