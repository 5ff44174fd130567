//! A fixed ring buffer (no allocation) of the predictor's samples and checkpoints.
//!
//! Written here rather than taken from a crate: the predictor finds items again by a
//! sequence number that counts every push and survives `clear` (the windows, checkpoints
//! and anchors hold such numbers across pushes), and rewrites prefix sums in place. The
//! `no_std`, allocation-free rings of the field (`heapless::HistoryBuffer`, `Deque`) index
//! from the oldest or newest item only, so this numbering would still be kept on top of
//! one; with it the whole structure is the 60 lines below.

/// A fixed ring buffer of the newest `N` items, numbered by a sequence that counts every
/// push (so that an item can be found again while it is kept).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Ring<T, const N: usize> {
    pub(super) items: [T; N],
    /// Index of the newest item.
    pub(super) head: usize,
    /// Items kept (≤ N).
    pub(super) len: usize,
    /// Sequence number of the next push.
    pub(super) pushed: u64,
}

impl<T: Copy, const N: usize> Ring<T, N> {
    pub(super) const fn new(fill: T) -> Self {
        Self { items: [fill; N], head: N - 1, len: 0, pushed: 0 }
    }

    pub(super) fn push(&mut self, item: T) {
        self.head = (self.head + 1) % N;
        self.items[self.head] = item;
        self.len = (self.len + 1).min(N);
        self.pushed += 1;
    }

    /// Forgets the items; the sequence goes on.
    pub(super) fn clear(&mut self) {
        self.len = 0;
    }

    pub(super) fn newest(&self) -> Option<&T> {
        (self.len > 0).then(|| &self.items[self.head])
    }

    /// The item `back` pushes before the newest (`back < len`).
    pub(super) fn back(&self, back: usize) -> &T {
        &self.items[(self.head + N - back) % N]
    }

    /// The items newest first.
    pub(super) fn iter(&self) -> impl Iterator<Item = &T> + '_ {
        (0..self.len).map(move |k| self.back(k))
    }

    /// Sequence number of the oldest item kept (`pushed` when empty).
    pub(super) fn oldest_sequence(&self) -> u64 {
        self.pushed - self.len as u64
    }

    /// Index in `items` of the item with sequence number `sequence`, if still kept: `sequence
    /// mod N`, since the `p`-th push (sequence `p − 1`) goes to `(N − 1 + p) mod N` (`head`
    /// starts at `N − 1` and `clear` leaves it), the same index as `head − back` for the
    /// item `back = pushed − 1 − sequence` pushes before the newest, without that arithmetic.
    #[inline]
    pub(super) fn index(&self, sequence: u64) -> Option<usize> {
        if sequence >= self.pushed {
            return None;
        }
        (self.pushed - sequence <= self.len as u64).then(|| (sequence % N as u64) as usize)
    }

    pub(super) fn get(&self, sequence: u64) -> Option<&T> {
        self.index(sequence).map(|i| &self.items[i])
    }

    /// The kept items from sequence `start` to the newest, oldest first, mutably (none when
    /// `start` is no longer kept): the slice from its index, then the one from the start of
    /// `items`, without an index computed per item.
    pub(super) fn from_mut(&mut self, start: u64) -> impl Iterator<Item = &mut T> + '_ {
        let (first, count) = match self.index(start) {
            Some(first) => (first, (self.pushed - start) as usize),
            None => (0, 0),
        };
        let (wrapped, tail) = self.items.split_at_mut(first);
        tail.iter_mut().chain(wrapped.iter_mut()).take(count)
    }
}

