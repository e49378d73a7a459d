//! What several of the agents' test files share.

/// A rayon pool of `threads` threads, to run a training under a given thread count.
pub fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("rayon pool")
}
