//! A seeded mutation fuzzer for the recording reader, the JSON and protobuf decoders,
//! replay and `info`: mutated recordings (bit flips, truncations, swapped, duplicated,
//! deleted and garbage records, edited payloads, length fields that claim gigabytes)
//! must give errors, never a panic, a hang or an allocation larger than the file.
//!
//! Each case derives a ChaCha8 RNG from (base seed, case index), picks one of a few
//! small seed recordings (zstd chunks from the stagecal writer, uncompressed chunks, no
//! chunks), applies 1–4 mutations and runs the bytes through [`FrameReader`] (in
//! memory), [`replay_file`] and [`info`] (from a file). `FUZZ_CASES` (default 3000)
//! sets the number of cases, `FUZZ_START` the first case index (to split a long run
//! over processes), `FUZZ_SEED` the base seed, `FUZZ_CASE=<seed>:<index>` re-runs one
//! case and prints its mutations and results:
//!
//! ```sh
//! FUZZ_CASES=1000000 cargo test --release --test fuzz_reader -- --nocapture
//! ```
//!
//! Memory: a counting global allocator records the largest single allocation of each
//! case, which must stay under [`alloc_bound`]. Hangs: the reader must end within a
//! number of items proportional to the file's size, and a watchdog aborts the run
//! (naming the case) if one case takes over a minute.

#[path = "fuzz_support/model.rs"]
mod model;
#[path = "fuzz_support/mutate.rs"]
mod mutate;
#[path = "fuzz_support/regressions.rs"]
mod regressions;

use model::Model;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stagecal::align::CaptureConfig;
use stagecal::format::info::info;
use stagecal::format::{FormatError, FrameReader, RecordingWriter};
use stagecal::model::{Event, Frame, Level, Preview, Role};
use stagecal::pipeline::replay::replay_file;
use stagecal::source::sim::{SimConfig, Simulation};
use std::alloc::{GlobalAlloc, Layout, System};
use std::io::{Cursor, Write as _};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

// ---------------------------------------------------------------- the allocator

/// Wraps the system allocator, recording the largest single allocation since the last
/// [`reset_max`]. A request over [`REFUSE_ABOVE`] is refused (the process then aborts
/// with "memory allocation failed") after printing the running case, so a bug that
/// asks for gigabytes names its case instead of swapping the machine.
struct CountingAlloc;

static MAX_ALLOC: AtomicUsize = AtomicUsize::new(0);
static CURRENT_CASE: AtomicU64 = AtomicU64::new(u64::MAX);
static CURRENT_SEED: AtomicU64 = AtomicU64::new(0);
/// Refused above this (1 GiB; `FUZZ_REFUSE_ABOVE` lowers it, to stop in a debugger
/// at an over-allocation).
static REFUSE_ABOVE: AtomicUsize = AtomicUsize::new(1 << 30);

fn note(size: usize) -> bool {
    MAX_ALLOC.fetch_max(size, Ordering::Relaxed);
    if size > REFUSE_ABOVE.load(Ordering::Relaxed) {
        // No allocation here: a fixed message and two numbers written by hand.
        let mut buf = [0u8; 160];
        let mut n = 0;
        let part = b"fuzz_reader: refused an allocation of (bytes, seed, case) ";
        buf[..part.len()].copy_from_slice(part);
        n += part.len();
        for v in [
            size as u64,
            CURRENT_SEED.load(Ordering::Relaxed),
            CURRENT_CASE.load(Ordering::Relaxed),
        ] {
            let mut digits = [0u8; 20];
            let mut i = digits.len();
            let mut x = v;
            loop {
                i -= 1;
                digits[i] = b'0' + (x % 10) as u8;
                x /= 10;
                if x == 0 {
                    break;
                }
            }
            let d = &digits[i..];
            if n + d.len() + 1 < buf.len() {
                buf[n..n + d.len()].copy_from_slice(d);
                n += d.len();
                buf[n] = b' ';
                n += 1;
            }
        }
        buf[n.min(159)] = b'\n';
        let _ = std::io::stderr().write_all(&buf[..=n.min(159)]);
        return false;
    }
    true
}

unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if !note(l.size()) {
            return std::ptr::null_mut();
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        if !note(l.size()) {
            return std::ptr::null_mut();
        }
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        if !note(new) {
            return std::ptr::null_mut();
        }
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

fn reset_max() {
    MAX_ALLOC.store(0, Ordering::Relaxed);
}

/// The largest single allocation a case of `file_len` bytes may make: 8 × the file
/// (the reader's buffer holds at most one record, which is at most the file, and a
/// `Vec` may double its capacity once on the way), with a floor of 4 MiB for what does
/// not scale with the file: `FrameReader::open`'s read buffer (up to 1 MiB), the
/// reader's record limit for small files (1 MiB, for compressed records larger than the
/// file) with its doubling, and the twin-free report code. A length field claiming
/// gigabytes must not get past this.
fn alloc_bound(file_len: usize) -> usize {
    (file_len * 8).max(4 << 20)
}

// ---------------------------------------------------------------- panics and hangs

/// Tests in this binary share the allocator's counters: they run one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

/// Panics of any thread (replay decodes on its own thread, whose panic replay itself
/// would swallow), recorded by the panic hook instead of printed.
static PANICS: Mutex<Vec<String>> = Mutex::new(Vec::new());
static QUIET: AtomicBool = AtomicBool::new(false);

fn install_hook() {
    static ONCE: OnceLock<()> = OnceLock::new();
    ONCE.get_or_init(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let msg = format!(
                "{} at {}",
                info.payload()
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| info.payload().downcast_ref::<String>().cloned())
                    .unwrap_or_default(),
                info.location().map(|l| l.to_string()).unwrap_or_default()
            );
            if let Ok(mut p) = PANICS.lock() {
                p.push(msg);
            }
            if !QUIET.load(Ordering::Relaxed) {
                default(info);
            }
        }));
        // The watchdog: one case taking a minute is a hang (cases take milliseconds).
        std::thread::spawn(|| {
            let mut last = (u64::MAX, Instant::now());
            loop {
                std::thread::sleep(Duration::from_secs(1));
                let c = CURRENT_CASE.load(Ordering::Relaxed);
                if c != last.0 {
                    last = (c, Instant::now());
                } else if c != u64::MAX && last.1.elapsed() > Duration::from_secs(60) {
                    eprintln!(
                        "fuzz_reader: case {}:{c} has run for 60 s: a hang (re-run it with FUZZ_CASE={}:{c})",
                        CURRENT_SEED.load(Ordering::Relaxed),
                        CURRENT_SEED.load(Ordering::Relaxed)
                    );
                    std::process::abort();
                }
            }
        });
    });
}

fn take_panics() -> Vec<String> {
    PANICS
        .lock()
        .map(|mut p| std::mem::take(&mut *p))
        .unwrap_or_default()
}

// ---------------------------------------------------------------- seeds

/// A short twin run: 2 channels at 2048 S/s (above twice the modes' 709 Hz), two small commands, about 3 s.
fn twin_frames() -> Vec<Frame> {
    let mut c = SimConfig::preset("paper-x").unwrap();
    c.daq.sample_rate_hz = 2048.0;
    c.daq.channels = vec![Role::Input, Role::X];
    c.program.sweep.from_um = 0.0;
    c.program.sweep.to_um = 2.0;
    c.program.sweep.count = 2;
    Simulation::new(c).unwrap().collect()
}

/// The frames written by the stagecal writer, a chunk closed every `flush_every`
/// messages, with one event and one preview so their decoders are fuzzed too.
fn writer_file(frames: &[Frame], flush_every: usize) -> Vec<u8> {
    let mut w = RecordingWriter::new("seed.mcap", Cursor::new(Vec::new())).unwrap();
    for (i, f) in frames.iter().enumerate() {
        match f {
            Frame::Session { log_time, session } => {
                w.write_session(*log_time, session).unwrap();
                let event = Event {
                    level: Level::Warn,
                    code: "gap".into(),
                    message: "a test event".into(),
                    channel: Some(1),
                };
                w.write_event(log_time + 1, &event).unwrap();
                let preview = Preview {
                    input_um: Some(1.0),
                    x_um: Some(0.3),
                    ..Preview::default()
                };
                w.write_preview(log_time + 2, &preview).unwrap();
            }
            Frame::Block {
                log_time,
                publish_time,
                block,
            } => w.write_block(*log_time, *publish_time, block).unwrap(),
            Frame::Command { log_time, command } => w.write_command(*log_time, command).unwrap(),
            _ => {}
        }
        if i % flush_every == flush_every - 1 {
            w.flush().unwrap();
        }
    }
    w.finish().unwrap().1.into_inner()
}

/// The same messages rewritten by the `mcap` writer with other options.
fn rewrite(file: &[u8], chunked: bool, chunk_size: u64) -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .use_chunks(chunked)
        .compression(None)
        .chunk_size(Some(chunk_size))
        .profile("stagecal")
        .create(Cursor::new(Vec::new()))
        .unwrap();
    for m in mcap::MessageStream::new(file).unwrap() {
        w.write(&m.unwrap()).unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

struct Seed {
    name: &'static str,
    bytes: Vec<u8>,
    model: Model,
    /// The length fields of `bytes`.
    fields: Vec<model::LenField>,
}

fn seeds() -> &'static [Seed] {
    static SEEDS: OnceLock<Vec<Seed>> = OnceLock::new();
    SEEDS.get_or_init(|| {
        let frames = twin_frames();
        let zstd = writer_file(&frames, 12);
        let plain = rewrite(&zstd, true, 2048);
        let flat = rewrite(&zstd, false, 0);
        [
            ("zstd-chunks", zstd),
            ("plain-chunks", plain),
            ("unchunked", flat),
        ]
        .into_iter()
        .map(|(name, bytes)| {
            let model = Model::parse(&bytes);
            let fields = model.write().1;
            Seed {
                name,
                model,
                fields,
                bytes,
            }
        })
        .collect()
    })
}

// ---------------------------------------------------------------- one case

/// What one case found wrong.
#[derive(Debug)]
struct Failure {
    seed: u64,
    index: u64,
    what: String,
    mutations: Vec<String>,
}

/// What one case did, for the summary.
struct Outcome {
    bytes: usize,
    max_alloc: usize,
    elapsed: Duration,
    /// Time in mutation and the reader, in replay, in info.
    stages: [Duration; 3],
    read_ok: bool,
}

/// The mutated file of case (seed, index) and the mutations applied.
fn make_case(seed: u64, index: u64) -> (&'static str, Vec<u8>, Vec<String>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let seeds = seeds();
    // The uncompressed seeds take structural mutations deeper: weight them up.
    let s = &seeds[[0, 0, 1, 1, 1, 2, 2][rng.random_range(0..7)]];
    let n = rng.random_range(1..=4);
    let structural = rng.random_range(0..=n);
    let mut done = Vec::new();
    let (mut bytes, fields) = if structural == 0 {
        (s.bytes.clone(), s.fields.clone())
    } else {
        let mut m = s.model.clone();
        for _ in 0..structural {
            for _ in 0..8 {
                if let Some(d) = mutate::structural(&mut rng, &mut m) {
                    done.push(d);
                    break;
                }
            }
        }
        m.write()
    };
    for _ in structural..n {
        done.push(mutate::bytes(&mut rng, &mut bytes, &fields));
    }
    (s.name, bytes, done)
}

/// Runs one case: the reader in memory, then replay and info from `path`.
fn run_case(seed: u64, index: u64, path: &Path, verbose: bool) -> Result<Outcome, Failure> {
    let t0 = Instant::now();
    let (seed_name, bytes, mutations) = make_case(seed, index);
    let fail = |what: String, mutations: &[String]| Failure {
        seed,
        index,
        what,
        mutations: mutations.to_vec(),
    };
    if verbose {
        println!(
            "case {seed}:{index}: seed file {seed_name}, {} bytes",
            bytes.len()
        );
        for m in &mutations {
            println!("  mutation: {m}");
        }
    }
    std::fs::write(path, &bytes).map_err(|e| fail(format!("writing the case: {e}"), &mutations))?;
    if verbose {
        println!("  the case's file: {}", path.display());
    }
    CURRENT_SEED.store(seed, Ordering::Relaxed);
    CURRENT_CASE.store(index, Ordering::Relaxed);
    take_panics();
    reset_max();
    // Each message needs at least a 31-byte record in the file, or a compressed chunk
    // that expands to it; 64 items per file byte is far beyond any honest reading.
    let cap = 64 * bytes.len() + 1024;
    let read = std::panic::catch_unwind(|| {
        let mut r =
            FrameReader::with_len("case.mcap", Cursor::new(&bytes), Some(bytes.len() as u64));
        let (mut items, mut ok, mut last_err) = (0usize, true, None);
        for item in r.by_ref() {
            items += 1;
            if let Err(e) = item {
                ok &= e.is_message_error();
                last_err = Some(e.to_string());
            }
            if items > cap {
                return Err(format!("the reader yielded over {cap} items: a hang"));
            }
        }
        if r.next().is_some() {
            return Err("the reader yielded an item after its end".into());
        }
        Ok((items, ok, last_err))
    });
    let read_alloc = MAX_ALLOC.load(Ordering::Relaxed);
    let t_read = t0.elapsed();
    reset_max();
    let replayed = std::panic::catch_unwind(|| {
        replay_file(path, &CaptureConfig::default(), &|_| {}).map(|r| r.points.len())
    });
    let replay_alloc = MAX_ALLOC.load(Ordering::Relaxed);
    let t_replay = t0.elapsed();
    reset_max();
    let informed = std::panic::catch_unwind(|| info(path).map(|i| i.complete));
    let info_alloc = MAX_ALLOC.load(Ordering::Relaxed);
    CURRENT_CASE.store(u64::MAX, Ordering::Relaxed);
    let panics = take_panics();
    if verbose {
        println!("  reader: {read:?} (largest allocation {read_alloc} bytes)");
        println!(
            "  replay: {:?} (largest allocation {replay_alloc} bytes)",
            replayed
                .as_ref()
                .map(|r| r.as_ref().map_err(FormatError::to_string))
        );
        println!(
            "  info:   {:?} (largest allocation {info_alloc} bytes)",
            informed
                .as_ref()
                .map(|r| r.as_ref().map_err(FormatError::to_string))
        );
    }
    if !panics.is_empty() {
        return Err(fail(format!("panic: {}", panics.join(" | ")), &mutations));
    }
    let read_ok = match read {
        Ok(Ok((_, ok, _))) => ok,
        Ok(Err(e)) => return Err(fail(e, &mutations)),
        Err(_) => return Err(fail("panic in the reader".into(), &mutations)),
    };
    if replayed.is_err() || informed.is_err() {
        return Err(fail("panic in replay or info".into(), &mutations));
    }
    let bound = alloc_bound(bytes.len());
    for (stage, a) in [
        ("reader", read_alloc),
        ("replay", replay_alloc),
        ("info", info_alloc),
    ] {
        if a > bound {
            return Err(fail(
                format!(
                    "{stage}: an allocation of {a} bytes for a file of {} bytes (bound {bound})",
                    bytes.len()
                ),
                &mutations,
            ));
        }
    }
    Ok(Outcome {
        bytes: bytes.len(),
        max_alloc: read_alloc.max(replay_alloc).max(info_alloc),
        elapsed: t0.elapsed(),
        stages: [t_read, t_replay - t_read, t0.elapsed() - t_replay],
        read_ok,
    })
}

fn env_u64(name: &str, default: u64) -> u64 {
    match std::env::var(name) {
        Ok(v) => v
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("{name}={v:?} is not a number")),
        Err(_) => default,
    }
}

#[test]
fn mutated_recordings_never_panic_hang_or_over_allocate() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    install_hook();
    if let Ok(v) = std::env::var("FUZZ_REFUSE_ABOVE") {
        REFUSE_ABOVE.store(
            v.parse().expect("FUZZ_REFUSE_ABOVE=<bytes>"),
            Ordering::Relaxed,
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("case.mcap");
    if let Ok(one) = std::env::var("FUZZ_CASE") {
        let (s, i) = one.split_once(':').expect("FUZZ_CASE=<seed>:<index>");
        let (s, i) = (s.parse().unwrap(), i.parse().unwrap());
        match run_case(s, i, &path, true) {
            Ok(o) => println!("case {s}:{i}: passed in {:?}", o.elapsed),
            Err(f) => panic!("case {s}:{i} failed: {}", f.what),
        }
        return;
    }
    let cases = env_u64("FUZZ_CASES", 3000);
    // Where the case indices start: a long run can be split over processes.
    let start = env_u64("FUZZ_START", 0);
    let seed = env_u64("FUZZ_SEED", 99_540_129);
    // The seeds themselves must read cleanly, or the mutations prove little.
    for s in seeds() {
        let frames: Result<Vec<_>, _> = FrameReader::new(s.name, Cursor::new(&s.bytes)).collect();
        let frames = frames.unwrap_or_else(|e| panic!("seed {}: {e}", s.name));
        assert!(
            frames.len() > 50,
            "seed {}: {} frames",
            s.name,
            frames.len()
        );
        assert_eq!(
            Model::parse(&s.bytes).write().0,
            s.bytes,
            "seed {} round trip",
            s.name
        );
    }
    QUIET.store(true, Ordering::Relaxed);
    let t0 = Instant::now();
    let mut stage_time = [Duration::ZERO; 3];
    let mut failures = Vec::new();
    let (mut clean, mut slowest, mut largest) =
        (0u64, (Duration::ZERO, 0u64), (0usize, 0u64, 0usize));
    for i in start..start + cases {
        match run_case(seed, i, &path, false) {
            Ok(o) => {
                clean += o.read_ok as u64;
                for (t, d) in stage_time.iter_mut().zip(o.stages) {
                    *t += d;
                }
                if o.elapsed > slowest.0 {
                    slowest = (o.elapsed, i);
                }
                if o.max_alloc > largest.0 {
                    largest = (o.max_alloc, i, o.bytes);
                }
            }
            Err(f) => {
                if failures.len() < 20 {
                    eprintln!(
                        "FAIL {}:{}: {} after {:?}",
                        f.seed, f.index, f.what, f.mutations
                    );
                }
                failures.push(f);
            }
        }
    }
    QUIET.store(false, Ordering::Relaxed);
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "fuzz_reader: {cases} cases ({start}..{}) in {secs:.1} s ({:.0} cases/s), seed {seed}, {} failures; {clean} read without a fatal error; \
         slowest case {seed}:{} ({:?}); largest allocation {} bytes (case {seed}:{}, file {} bytes)",
        start + cases,
        cases as f64 / secs,
        failures.len(),
        slowest.1,
        slowest.0,
        largest.0,
        largest.1,
        largest.2
    );
    println!(
        "fuzz_reader: time in mutation + reader {:.1} s, replay {:.1} s, info {:.1} s",
        stage_time[0].as_secs_f64(),
        stage_time[1].as_secs_f64(),
        stage_time[2].as_secs_f64()
    );
    assert!(
        failures.is_empty(),
        "{} of {cases} cases failed; first: {:?}",
        failures.len(),
        failures.first()
    );
}
