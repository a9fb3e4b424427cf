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

/// Replay fits the ring-downs on a thread of its own (the aligner defers them): its
/// dynamics must be exactly those of an aligner that fits each ring-down as it captures
/// the point, on every shipped recording with a ring (paper-x and paper-y).
#[test]
fn replay_fits_the_same_ring_downs_as_the_aligner_inline() {
    use stagecal::align::{Aligner, CaptureConfig, Output};
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for name in ["paper-x", "paper-y"] {
        let path = root.join(format!("recordings/{name}.mcap"));
        let mut aligner: Option<Aligner> = None;
        let mut fits = Vec::new();
        let mut take = |o: Vec<Output>| {
            for x in o {
                if let Output::Point(p) = x {
                    assert!(p.pending_fit.is_none(), "{name}: not deferred");
                    fits.extend(p.ringdown);
                }
            }
        };
        for f in frames(&path) {
            match f {
                Frame::Session { session, .. } => {
                    aligner = Some(Aligner::new(session, CaptureConfig::default()))
                }
                f => take(aligner.as_mut().unwrap().push_frame(f)),
            }
        }
        take(aligner.unwrap().finish());
        assert!(fits.len() >= 10, "{name}: only {} ring-downs", fits.len());
        let run =
            stagecal::pipeline::replay::replay_file(&path, &CaptureConfig::default(), &|_| {})
                .unwrap();
        assert_eq!(
            run.dynamics,
            stagecal::analysis::summarize_dynamics(&fits),
            "{name}"
        );
    }
}
