//! Firmware simulation (issue 5): the controller under a deterministic slot scheduler.
