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
    match m.lock() {
        Ok(g) => g,
        Err(p) => {
            POISONED.fetch_add(1, Ordering::Relaxed);
            tracing::error!(
                lock = what,
                "a thread panicked while holding this lock; going on with its data"
            );
            p.into_inner()
        }
    }
}

/// How many times a poisoned lock was taken over in this process.
pub fn poisoned() -> u64 {
    POISONED.load(Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    use super::*;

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
