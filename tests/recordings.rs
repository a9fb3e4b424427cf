//! The shipped sample recordings are what `recordings/README.md` says: regenerating
//! each with its command gives the same messages.

use stagecal::format::FrameReader;
use stagecal::model::Frame;
use stagecal::source::sim::{SimConfig, Simulation};
use std::path::Path;

fn frames(path: &Path) -> Vec<Frame> {
    FrameReader::open(path)
        .unwrap()
        .collect::<Result<Vec<_>, _>>()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn check(preset: &str, seed: u64) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let shipped = root.join(format!("recordings/{preset}.mcap"));
    let size = std::fs::metadata(&shipped).unwrap().len();
    assert!(size < 8 << 20, "{preset}: {size} bytes is over 8 MiB");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("again.mcap");
    let mut c = SimConfig::preset(preset).unwrap();
    c.seed = seed;
    stagecal::pipeline::simulate::simulate_to(c.clone(), &out, false).unwrap();
    let a = frames(&shipped);
    let b = frames(&out);
    assert_eq!(a.len(), b.len(), "{preset}: message count");
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x, y, "{preset}: message {i} differs");
    }
    // and the generator itself yields exactly those frames
    let direct: Vec<Frame> = Simulation::new(c).unwrap().collect();
    assert_eq!(direct.len(), a.len(), "{preset}: generator count");
    for (i, (x, y)) in direct.iter().zip(&a).enumerate() {
        assert_eq!(x, y, "{preset}: generator message {i} differs");
    }
}

#[test]
fn paper_x_regenerates_identically() {
    check("paper-x", 4);
}

#[test]
fn paper_y_regenerates_identically() {
    check("paper-y", 4);
}

#[test]
fn paper_resolution_x_regenerates_identically() {
    check("paper-resolution-x", 3);
}
