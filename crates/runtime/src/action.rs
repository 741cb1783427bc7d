//! The robot's discrete action space, shared by the nets, the simulator and the drivers.

use serde::{Deserialize, Serialize};

/// One of the agent's four discrete moves (paper: stay, rotate left θ, rotate right θ, forward x).
///
/// The numeric value is the index into the nets' action logits, so it is part of the model contract.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum Action {
    Stay = 0,
    Left = 1,
    Right = 2,
    Forward = 3,
}

impl Action {
    /// Number of actions: the width of every action-logit tensor.
    pub const COUNT: usize = 4;
    /// All actions in logit order.
    pub const ALL: [Action; 4] = [Action::Stay, Action::Left, Action::Right, Action::Forward];
    /// The moves: what random interaction draws from, uniformly (paper: "random actions").
    pub const MOVES: [Action; 3] = [Action::Left, Action::Right, Action::Forward];
    /// Names in logit order, as written in the models' `vmsr.actions` metadata.
    pub const NAMES: [&'static str; 4] = ["stay", "left", "right", "forward"];

    /// Index into action logits.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The action at logit index `i`, if there is one.
    pub fn from_index(i: usize) -> Option<Action> {
        Action::ALL.get(i).copied()
    }

    /// Lower-case name, as in the run log and model metadata.
    pub fn name(self) -> &'static str {
        Action::NAMES[self.index()]
    }
}

impl std::fmt::Display for Action {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_round_trip() {
        for a in Action::ALL {
            assert_eq!(Action::from_index(a.index()), Some(a));
        }
        assert_eq!(Action::from_index(4), None);
        assert_eq!(Action::Forward.name(), "forward");
    }
}
