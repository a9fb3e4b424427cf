//! One way to take a lock ([`lock`]).
//!
//! A std mutex is *poisoned* when a thread panicked while it held it. Every value
//! stagecal guards is replaced whole or counted under its lock, so the data a panic
//! leaves is at worst one update short, never torn: the thread that comes next goes on
//! with it, and the poisoning is an error in the log, naming the lock, and counted
//! ([`poisoned`]). Going on never skips the write the caller came to make: a lock
//! taken with `.lock().ok()` or `if let Ok(..)` would drop it without a word.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};

static POISONED: AtomicU64 = AtomicU64::new(0);

/// Locks `m` (`what` names it for the log); a poisoned lock is logged as an error,
/// counted, and taken over.
pub fn lock<'a, T>(m: &'a Mutex<T>, what: &str) -> MutexGuard<'a, T> {
    m.lock()
        .unwrap_or_else(|p| taken_over(p.into_inner(), what))
}

/// Locks `m` when no one holds it (`None` when someone does); a poisoned lock as
/// [`lock`].
pub fn try_lock<'a, T>(m: &'a Mutex<T>, what: &str) -> Option<MutexGuard<'a, T>> {
    match m.try_lock() {
        Ok(g) => Some(g),
        Err(std::sync::TryLockError::WouldBlock) => None,
        Err(std::sync::TryLockError::Poisoned(p)) => Some(taken_over(p.into_inner(), what)),
    }
}

/// A poisoned lock's guard, logged and counted.
fn taken_over<G>(guard: G, what: &str) -> G {
    POISONED.fetch_add(1, Ordering::Relaxed);
    tracing::error!(
        lock = what,
        "a thread panicked while holding this lock; going on with its data"
    );
    guard
}

/// How many times a poisoned lock was taken over in this process.
pub fn poisoned() -> u64 {
    POISONED.load(Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every `.lock()` of the product's code outside this file: one way to take a lock
    /// is only one if nothing else takes them (the standard streams' own locks, the
    /// file locks of `datadir` and a line marked "(not a std mutex)" are not std
    /// mutexes).
    #[test]
    fn every_mutex_in_the_product_is_taken_through_this_module() {
        fn walk(dir: &std::path::Path, out: &mut Vec<String>) {
            for e in std::fs::read_dir(dir).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    walk(&p, out);
                    continue;
                }
                let name = p.file_name().unwrap().to_string_lossy().into_owned();
                if !name.ends_with(".rs") || name == "tests.rs" || p.ends_with("src/sync.rs") {
                    continue;
                }
                let text = std::fs::read_to_string(&p).unwrap();
                let lines: Vec<&str> = text.lines().collect();
                for (i, line) in lines.iter().enumerate() {
                    // An inline test module ends the product's code of a file.
                    let next = lines.get(i + 1).map_or("", |l| l.trim());
                    if line.starts_with("#[cfg(test)]")
                        && next.starts_with("mod ")
                        && next.ends_with('{')
                    {
                        break;
                    }
                    if line.contains("(not a std mutex)") {
                        continue;
                    }
                    let code = line.split("//").next().unwrap_or("");
                    let hits = code.matches(".lock()").count()
                        - code.matches("stdout().lock()").count()
                        - code.matches("stderr().lock()").count()
                        - code.matches("stdin().lock()").count();
                    let tries = code.matches(".try_lock()").count()
                        - code.matches("file.try_lock()").count();
                    if hits + tries > 0 {
                        out.push(format!("{}:{}: {}", p.display(), i + 1, line.trim()));
                    }
                }
            }
        }
        let mut found = Vec::new();
        walk(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src"),
            &mut found,
        );
        assert!(
            found.is_empty(),
            "locks taken another way:\n{}",
            found.join("\n")
        );
    }

    #[test]
    fn a_poisoned_lock_is_taken_over_with_its_data_and_counted() {
        let m = std::sync::Arc::new(Mutex::new(vec![1]));
        let m2 = m.clone();
        let _ = std::thread::spawn(move || {
            let mut g = m2.lock().unwrap();
            g.push(2);
            panic!("a panic while holding the lock");
        })
        .join();
        assert!(m.is_poisoned());
        let before = poisoned();
        lock(&m, "test").push(3);
        assert_eq!(*lock(&m, "test"), vec![1, 2, 3]);
        assert!(poisoned() > before);
    }
}
