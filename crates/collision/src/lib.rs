//! Collision checking (see the collision issue).
