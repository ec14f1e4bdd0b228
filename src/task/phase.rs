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

/// Declares a task's phase enum, `Done` last: the enum (the first phase its default, names
/// in kebab case for serde), `ALL` in order, `COUNT` (the phases an episode can be in,
/// `Done` excluded), `index`, `name` and its [`PhaseSequence`]. The pick and the lay declare
/// theirs with it, so the two cannot drift apart in what a phase offers.
macro_rules! phase_enum {
    (
        $(#[$meta:meta])*
        $vis:vis enum $name:ident {
            $first:ident => $first_name:literal,
            $($variant:ident => $variant_name:literal),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(
            Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord,
            serde::Serialize, serde::Deserialize,
        )]
        #[serde(rename_all = "kebab-case")]
        $vis enum $name {
            #[default]
            $first,
            $($variant),+
        }

        impl $name {
            /// Every phase in order, `Done` last.
            pub const ALL: [$name; 1 + [$($variant_name),+].len()] =
                [$name::$first, $($name::$variant),+];
            /// Phases an episode can be in (`Done` excluded).
            pub const COUNT: usize = Self::ALL.len() - 1;

            pub fn index(self) -> usize {
                self as usize
            }

            pub fn name(self) -> &'static str {
                match self {
                    $name::$first => $first_name,
                    $($name::$variant => $variant_name),+
                }
            }
        }

        impl $crate::task::phase::PhaseSequence for $name {
            const ORDER: &'static [Self] = &$name::ALL;
        }
    };
}
pub(crate) use phase_enum;
