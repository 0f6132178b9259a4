//! Independent runs on a few threads (the paper's branches of `lienm bench` and `lienm
//! reproduce`): each thread takes the next index until none is left, and the caller sees each
//! result as it finishes, on its own thread, then all of them in index order.

/// Runs `work(i)` for every `i < count` on `threads` threads (at least one), calls `done(i, &r)`
/// on the calling thread as each finishes, and returns the results in index order.
pub fn each<R: Send>(count: usize, threads: usize, work: impl Fn(usize) -> R + Sync, mut done: impl FnMut(usize, &R)) -> Vec<R> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let (tx, rx) = std::sync::mpsc::channel();
    let mut results: Vec<(usize, R)> = Vec::with_capacity(count);
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            let (tx, next, work) = (tx.clone(), &next, &work);
            scope.spawn(move || {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if i >= count {
                        break;
                    }
                    let _ = tx.send((i, work(i)));
                }
            });
        }
        drop(tx);
        for (i, r) in rx.iter() {
            done(i, &r);
            results.push((i, r));
        }
    });
    results.sort_by_key(|r| r.0);
    results.into_iter().map(|(_, r)| r).collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_index_runs_once_and_the_results_come_back_in_order() {
        let mut seen = Vec::new();
        let out = super::each(7, 3, |i| i * i, |i, r| seen.push((i, *r)));
        assert_eq!(out, [0, 1, 4, 9, 16, 25, 36]);
        seen.sort();
        assert_eq!(seen, (0..7).map(|i| (i, i * i)).collect::<Vec<_>>());
        assert!(super::each(0, 2, |i| i, |_, _| {}).is_empty());
    }
}
