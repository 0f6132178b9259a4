//! The shipped branches keep their bits: the whole of `jobs/cc-nnm1-se2.json` (268 points: both
//! folds of the 5:1 tongue with NNM3 and the jump over the 7:1 one with NNM5) and the first 60
//! points of `jobs/cc-nnm1-vk.json`, computed through the same builder as `lienm run`, must
//! equal the fixture in `tests/data/` field for field and bit for bit (checkpoints included).
//! A change that moves one bit of a stored branch fails here; regenerate the fixture only for
//! a change that is meant to alter the numbers, and say so in its commit.
//!
//! Regenerate: `LIENM_WRITE_FIXTURE=1 cargo test --test fixture`.

use lienm::job::{JobSpec, build};
use lienm::nnm::{BranchPoint, Sink};
use lienm::store::checkpoint;
use sha2::{Digest, Sha256};

struct Collect(Vec<BranchPoint>);

impl Sink for Collect {
    fn accept(&mut self, p: &BranchPoint) -> Result<(), String> {
        self.0.push(p.clone());
        Ok(())
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn bits(v: f64) -> String {
    format!("{:016x}", v.to_bits())
}

/// One line per point: every number as its IEEE bits, the labels, and the SHA-256 of the
/// Floquet multipliers' and of the checkpoint's bytes (the state the next step starts from).
fn line(p: &BranchPoint) -> String {
    let probes: Vec<String> = p.probes.iter().flatten().map(|v| bits(*v)).collect();
    let mu: Vec<u8> = p.multipliers.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
    format!(
        "seq={} T={} f={} E={} step={} residual={} iterations={} stable={} fold={} interaction={:?} skipped={:?} probes={} mu={} cp={}",
        p.seq,
        bits(p.period_s),
        bits(p.frequency_hz),
        bits(p.energy_j),
        bits(p.step),
        bits(p.residual),
        p.iterations,
        p.stable,
        p.is_fold(),
        p.fold_label(),
        p.jump_label(),
        probes.join(","),
        hex(&Sha256::digest(mu)),
        hex(&Sha256::digest(checkpoint::encode(&p.checkpoint))),
    )
}

fn check(job: &str, points: usize) {
    let root = env!("CARGO_MANIFEST_DIR");
    let text = std::fs::read_to_string(format!("{root}/jobs/{job}.json")).unwrap();
    let mut spec = JobSpec::from_json(&text).unwrap();
    spec.continuation.max_points = points;
    let model = build::model(&spec).unwrap();
    let mut sink = Collect(Vec::new());
    build::continuation(&spec, model.as_ref(), 1).run(None, 0, &mut sink).unwrap();
    let got: Vec<String> = sink.0.iter().map(line).collect();
    let path = format!("{root}/tests/data/{job}-prefix.txt");
    if std::env::var_os("LIENM_WRITE_FIXTURE").is_some() {
        std::fs::write(&path, got.join("\n") + "\n").unwrap();
    }
    let want: Vec<String> = std::fs::read_to_string(&path).unwrap().lines().map(str::to_string).collect();
    assert_eq!(got.len(), want.len(), "{job}: number of points");
    for (g, w) in got.iter().zip(&want) {
        assert!(g == w, "{job}: point differs from the fixture\n got: {}\nwant: {}", &g[..g.len().min(400)], &w[..w.len().min(400)]);
    }
}

#[test]
fn cc_nnm1_se2_keeps_its_checkpoints_bit_for_bit() {
    // more than the branch has: it stops by itself at 3 thicknesses
    check("cc-nnm1-se2", 1500);
}

#[test]
fn cc_nnm1_vk_keeps_its_checkpoints_bit_for_bit() {
    check("cc-nnm1-vk", 60);
}
