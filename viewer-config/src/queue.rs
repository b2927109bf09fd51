//! A bounded multi-producer queue that drops the **oldest** item when full, and counts drops.
//!
//! It sits between Zenoh's receive callback and each Rerun sink worker: the producer side
//! ([`DropOldestQueue::push`]) never blocks on the consumer, so a slow or absent viewer can only
//! cost old rows (counted in [`QueueStats::dropped`]), never stall Zenoh or the estimator.

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// Counters of a [`DropOldestQueue`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct QueueStats {
    /// Items accepted by `push` (including those later dropped).
    pub pushed: u64,
    /// Items discarded because the queue was full (the oldest ones).
    pub dropped: u64,
    /// Items refused because the queue was already closed.
    pub rejected: u64,
    /// Items handed to the consumer.
    pub popped: u64,
    /// Items waiting now.
    pub len: usize,
}

struct State<T> {
    items: VecDeque<T>,
    closed: bool,
    pushed: u64,
    dropped: u64,
    rejected: u64,
    popped: u64,
}

/// Bounded queue; when full, `push` evicts the oldest item.
pub struct DropOldestQueue<T> {
    capacity: usize,
    state: Mutex<State<T>>,
    ready: Condvar,
}

impl<T> DropOldestQueue<T> {
    /// A queue holding at most `capacity` items (at least 1).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            capacity,
            state: Mutex::new(State {
                items: VecDeque::with_capacity(capacity.min(1 << 16)),
                closed: false,
                pushed: 0,
                dropped: 0,
                rejected: 0,
                popped: 0,
            }),
            ready: Condvar::new(),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State<T>> {
        // A panicking holder cannot leave the deque itself inconsistent; keep going.
        self.state
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Capacity in items.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Add an item without ever waiting for the consumer. Returns `true` if an old item had to
    /// be dropped to make room. After [`close`](Self::close) the item is refused (counted in
    /// `rejected`). Invariant: `pushed == popped + dropped + len`.
    pub fn push(&self, item: T) -> bool {
        let mut st = self.lock();
        if st.closed {
            st.rejected += 1;
            return true;
        }
        st.pushed += 1;
        let mut evicted = false;
        if st.items.len() >= self.capacity {
            st.items.pop_front();
            st.dropped += 1;
            evicted = true;
        }
        st.items.push_back(item);
        drop(st);
        self.ready.notify_one();
        evicted
    }

    /// Move up to `max` items into `out`, waiting at most `timeout` for the first one.
    /// Returns `false` once the queue is closed and empty (the consumer should stop).
    pub fn pop_batch(&self, out: &mut Vec<T>, max: usize, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        let mut st = self.lock();
        while st.items.is_empty() && !st.closed {
            let now = Instant::now();
            if now >= deadline {
                return true;
            }
            st = match self.ready.wait_timeout(st, deadline - now) {
                Ok((guard, _)) => guard,
                Err(poisoned) => poisoned.into_inner().0,
            };
        }
        let n = st.items.len().min(max);
        out.extend(st.items.drain(..n));
        st.popped += n as u64;
        !(st.closed && st.items.is_empty() && n == 0)
    }

    /// Stop accepting items; the consumer drains what is left, then `pop_batch` returns `false`.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }

    /// Current counters.
    pub fn stats(&self) -> QueueStats {
        let st = self.lock();
        QueueStats {
            pushed: st.pushed,
            dropped: st.dropped,
            rejected: st.rejected,
            popped: st.popped,
            len: st.items.len(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn full_queue_drops_the_oldest_and_counts() {
        let q = DropOldestQueue::new(3);
        assert!(!q.push(1));
        assert!(!q.push(2));
        assert!(!q.push(3));
        assert!(q.push(4), "4th push into a 3-slot queue must evict");
        assert!(q.push(5));
        let mut out = Vec::new();
        assert!(q.pop_batch(&mut out, 10, Duration::from_millis(1)));
        assert_eq!(
            out,
            vec![3, 4, 5],
            "the two oldest items are gone, order kept"
        );
        let s = q.stats();
        assert_eq!((s.pushed, s.dropped, s.popped, s.len), (5, 2, 3, 0));
    }

    #[test]
    fn pop_batch_respects_max_and_times_out_empty() {
        let q = DropOldestQueue::new(100);
        for i in 0..10 {
            q.push(i);
        }
        let mut out = Vec::new();
        q.pop_batch(&mut out, 4, Duration::from_millis(1));
        assert_eq!(out, vec![0, 1, 2, 3]);
        out.clear();
        q.pop_batch(&mut out, 100, Duration::from_millis(1));
        assert_eq!(out.len(), 6);
        out.clear();
        let t0 = Instant::now();
        assert!(q.pop_batch(&mut out, 100, Duration::from_millis(30)));
        assert!(out.is_empty());
        assert!(
            t0.elapsed() >= Duration::from_millis(25),
            "waited for the timeout"
        );
    }

    #[test]
    fn producer_never_blocks_when_consumer_is_stuck() {
        // Nobody pops: 100k pushes into a 1k queue must finish and keep only the newest 1k.
        let q = Arc::new(DropOldestQueue::new(1000));
        let t0 = Instant::now();
        for i in 0..100_000u32 {
            q.push(i);
        }
        assert!(t0.elapsed() < Duration::from_secs(5));
        let s = q.stats();
        assert_eq!(s.len, 1000);
        assert_eq!(s.dropped, 99_000);
        let mut out = Vec::new();
        q.pop_batch(&mut out, 1, Duration::ZERO);
        assert_eq!(out, vec![99_000]);
    }

    #[test]
    fn close_wakes_the_consumer_and_ends_after_drain() {
        let q = Arc::new(DropOldestQueue::new(10));
        q.push(7);
        let q2 = Arc::clone(&q);
        let h = std::thread::spawn(move || {
            let mut all = Vec::new();
            let mut buf = Vec::new();
            while q2.pop_batch(&mut buf, 10, Duration::from_secs(5)) {
                all.append(&mut buf);
            }
            all
        });
        std::thread::sleep(Duration::from_millis(20));
        q.close();
        let got = h.join().expect("consumer thread");
        assert_eq!(got, vec![7]);
        assert!(q.push(8), "push after close is refused");
        let s = q.stats();
        assert_eq!((s.rejected, s.dropped), (1, 0));
        assert_eq!(s.pushed, s.popped + s.dropped + s.len as u64);
    }
}
