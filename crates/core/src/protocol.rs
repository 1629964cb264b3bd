//! The host <-> board wire protocol (written in the firmware-sim issue).
