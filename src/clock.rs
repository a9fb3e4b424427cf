//! The host's wall clock, for the shell only: the daemon's session and store
//! timestamps, the bench's kill time. The functional core (`align`, `analysis`, `stage`)
//! never calls it; its time is the data's time.

/// Host time now, ns since the epoch (0 for a clock before 1970).
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
