//! Criterion benchmarks of the hot paths: decoding a recording, and aligning its
//! frames. `cargo bench` prints samples per second; the issue-level figures (replay
//! against the bare loop, memory, scaling) come from `stagecal bench replay`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use stagecal::align::{Aligner, CaptureConfig};
use stagecal::format::FrameReader;
use stagecal::model::Frame;
use std::path::Path;

fn frames() -> Vec<Frame> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/paper-x.mcap");
    FrameReader::open(&path)
        .expect("open the sample recording")
        .collect::<Result<Vec<_>, _>>()
        .expect("read the sample recording")
}

fn samples(frames: &[Frame]) -> u64 {
    frames
        .iter()
        .map(|f| match f {
            Frame::Block { block, .. } => block.counts.len() as u64,
            _ => 0,
        })
        .sum()
}

fn bench(c: &mut Criterion) {
    let frames = frames();
    let n = samples(&frames);
    let mut g = c.benchmark_group("pipeline");
    g.throughput(Throughput::Elements(n));
    g.sample_size(10);
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings/paper-x.mcap");
    g.bench_function("decode paper-x.mcap", |b| {
        b.iter(|| FrameReader::open(&path).map(|r| r.count()).unwrap_or(0))
    });
    g.bench_function("align paper-x frames", |b| {
        b.iter(|| {
            let mut al: Option<Aligner> = None;
            let mut points = 0usize;
            for f in &frames {
                let out = match f {
                    Frame::Session { session, .. } => {
                        al = Some(Aligner::new(session.clone(), CaptureConfig::default()));
                        continue;
                    }
                    Frame::Block {
                        log_time, block, ..
                    } => al.as_mut().map(|a| a.push_block(*log_time, block)),
                    Frame::Command { log_time, command } => al
                        .as_mut()
                        .map(|a| a.push_command(*log_time, command.clone())),
                    _ => None,
                };
                points += out.map_or(0, |o| o.len());
            }
            points + al.map_or(0, |a| a.finish().len())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
