//! The aligner against the twin's truth.

use stagecal::align::{Aligner, CaptureConfig, Captured, Output};
use stagecal::model::Frame;
use stagecal::source::sim::{SimConfig, Simulation, Truth};

fn run(c: SimConfig) -> (Vec<Captured>, Vec<String>, Truth) {
    let sim = Simulation::new(c).unwrap();
    let truth = sim.truth().clone();
    let mut al: Option<Aligner> = None;
    let mut pts = Vec::new();
    let mut ev = Vec::new();
    let take = |o: Vec<Output>, pts: &mut Vec<Captured>, ev: &mut Vec<String>| {
        for x in o {
            match x {
                Output::Point(p) => pts.push(p),
                Output::Event(e) => ev.push(e.message),
            }
        }
    };
    for f in sim {
        match f {
            Frame::Session { session, .. } => {
                al = Some(Aligner::new(session, CaptureConfig::default()))
            }
            Frame::Block {
                log_time, block, ..
            } => {
                let o = al.as_mut().unwrap().push_block(log_time, &block);
                take(o, &mut pts, &mut ev)
            }
            Frame::Command { log_time, command } => {
                let o = al.as_mut().unwrap().push_command(log_time, command);
                take(o, &mut pts, &mut ev)
            }
            _ => {}
        }
    }
    let o = al.unwrap().finish();
    take(o, &mut pts, &mut ev);
    (pts, ev, truth)
}

#[test]
fn paper_x_points_match_truth() {
    let (pts, ev, truth) = run(SimConfig::preset("paper-x").unwrap());
    assert!(ev.is_empty(), "{ev:#?}");
    assert_eq!(pts.len(), truth.points.len());
    let p0 = &pts[0];
    let t0 = &truth.points[0];
    for (p, t) in pts.iter().zip(&truth.points) {
        let di = (p.mean[0].unwrap() - p0.mean[0].unwrap()) - t.relative.input_um;
        let dx = (p.mean[1].unwrap() - p0.mean[1].unwrap()) - t.relative.x_um;
        println!(
            "{} settle {:.3}s n {} di {:+.4} dx {:+.4}",
            p.command.command_id, p.settle_s, p.samples, di, dx
        );
        assert!(di.abs() < 0.05 && dx.abs() < 0.05);
    }
    let _ = t0;
}
