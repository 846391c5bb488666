//! CPU time of the process, for rates that a busy machine disturbs less than wall-clock ones.

/// CPU time of the whole process so far, every thread counted, including threads that have
/// ended (the render's workers do): `getrusage(RUSAGE_SELF)`, user plus system time.
pub fn process_cpu_seconds() -> Option<f64> {
    // SAFETY: `getrusage` only writes the struct it is given, which is zero-initialised POD.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return None;
    }
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    Some(t(u.ru_utime) + t(u.ru_stime))
}
