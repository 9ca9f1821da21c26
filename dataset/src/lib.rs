//! Training data: episodes run by a policy (the scripted expert by default) over any suite,
//! with both cameras, the state, the actions and the ground-truth tracks, written as a LeRobot
//! dataset that LeRobot's own loader reads.

pub mod video;
