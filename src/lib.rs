//! cornerplan
