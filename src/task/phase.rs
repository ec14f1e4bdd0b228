//! What the phased tasks (the pick, the lay) share about their phases.

/// A task's phases in order, `Done` last: the order an episode moves through them and
/// the one-hot block of the observation that names the current one.
pub trait PhaseSequence: Copy + PartialEq + 'static {
    /// Every phase in order, `Done` last.
    const ORDER: &'static [Self];

    /// The phase after this one (`Done` stays `Done`).
    fn next(self) -> Self {
        let at = Self::ORDER.iter().position(|p| *p == self).unwrap_or(0);
        Self::ORDER[(at + 1).min(Self::ORDER.len() - 1)]
    }

    /// The phase an observation's one-hot block names (the first phase if none is set;
    /// `Done` is never observed, an episode ends there).
    fn from_one_hot(v: &[f32]) -> Self {
        v.iter()
            .take(Self::ORDER.len() - 1)
            .position(|x| *x > 0.5)
            .map_or(Self::ORDER[0], |i| Self::ORDER[i])
    }
}
