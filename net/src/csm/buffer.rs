//! The FIFO of figure 1.9: a fixed-capacity ring of N-DOF samples, allocated once.

/// A ring buffer of `[f64; N]` samples (wave units) with a capacity fixed at
/// construction; no operation after [`SampleRing::new`] allocates.
#[derive(Debug, Clone)]
pub struct SampleRing<const N: usize> {
    slots: Box<[[f64; N]]>,
    head: usize,
    len: usize,
}

impl<const N: usize> SampleRing<N> {
    /// A ring holding at most `capacity` samples (at least 1).
    pub fn new(capacity: usize) -> Self {
        SampleRing {
            slots: vec![[0.0; N]; capacity.max(1)].into_boxed_slice(),
            head: 0,
            len: 0,
        }
    }

    /// Maps an index in 0..2·capacity into the ring (cheaper than `%`).
    fn wrap(&self, i: usize) -> usize {
        if i >= self.slots.len() {
            i - self.slots.len()
        } else {
            i
        }
    }

    /// Samples it can hold.
    pub fn capacity(&self) -> usize {
        self.slots.len()
    }

    /// Samples it holds.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when it holds nothing.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Free slots.
    pub fn free(&self) -> usize {
        self.capacity() - self.len
    }

    /// Fill fraction len / capacity in [0, 1].
    pub fn fill(&self) -> f64 {
        self.len as f64 / self.capacity() as f64
    }

    /// Appends a sample; returns false (and stores nothing) when full.
    pub fn push_back(&mut self, x: [f64; N]) -> bool {
        if self.len == self.capacity() {
            return false;
        }
        let i = self.wrap(self.head + self.len);
        self.slots[i] = x;
        self.len += 1;
        true
    }

    /// Removes and returns the oldest sample.
    pub fn pop_front(&mut self) -> Option<[f64; N]> {
        if self.len == 0 {
            return None;
        }
        let x = self.slots[self.head];
        self.head = self.wrap(self.head + 1);
        self.len -= 1;
        Some(x)
    }

    /// The newest sample, for merging into it when full.
    pub fn back_mut(&mut self) -> Option<&mut [f64; N]> {
        if self.len == 0 {
            return None;
        }
        let i = self.wrap(self.head + self.len - 1);
        Some(&mut self.slots[i])
    }

    /// The held samples, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &[f64; N]> {
        (0..self.len).map(move |j| &self.slots[self.wrap(self.head + j)])
    }
}
