//! # regrasp-tests
//!
//! The workspace's end-to-end tests live in `tests/tests/`; this library is their harness:
//!
//! | module | what |
//! | --- | --- |
//! | [`qemu`] | finding the tools, building the firmware's QEMU images, running them |
//! | [`report`] | parsing the report lines the images print over semihosting |
//! | [`compare`] | judging the target's test-vector results against the host's |
//! | [`servo_sim`] | a simulated RS30x servo bus (lagging servos, injected faults), also behind QEMU's USART2 |
//! | [`monitor_rig`] | the execution monitor's QEMU rig: firmware, simulated bus, the monitored plan, the `regrasp` binary |
//!
//! The QEMU tests: `cargo test -p regrasp-tests` runs them all (`qemu_vectors`, the core's test
//! vectors on the emulated Cortex-M4F; `qemu_firmware`, the firmware boots and keeps time).
//! They need `qemu-system-arm` and the `thumbv7em-none-eabihf` target (`scripts/install-deps.sh`);
//! without them they fail, unless `REGRASP_SKIP_QEMU=1` is set.

pub mod compare;
pub mod monitor_rig;
pub mod qemu;
pub mod report;
pub mod servo_bus;
pub mod servo_sim;
