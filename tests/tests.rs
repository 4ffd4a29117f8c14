//! One integration-test binary; topics in modules.

mod suite;
