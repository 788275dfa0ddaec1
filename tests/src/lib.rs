//! # regrasp-tests
//!
//! The workspace's end-to-end tests live in `tests/tests/`; this library is their harness:
//!
//! | module | what |
//! | --- | --- |
//! | [`binary`] | the `regrasp` binary of this build, for the command-line tests |
//! | [`qemu`] | finding the tools, building the firmware's QEMU images, running an image to its end |
//! | [`emulator`] | the firmware running in QEMU while a test talks to it (pty host link, captured or simulated servo bus), scratch directories |
//! | [`report`] | parsing the report lines the images print over semihosting |
//! | [`compare`] | judging the target's test-vector results against the host's |
//! | [`firmware`] | building the firmware for either board (QEMU images, the real board's image) |
//! | [`elf_size`] | an image's use of the STM32F405's flash, RAM and CCM, from its ELF headers |
//! | [`servo_bus`] | decoding a captured servo bus, and walking it the way the RS30x manual lays packets out |
//! | [`servo_sim`] | a simulated RS30x servo bus (lagging servos, injected faults), also behind QEMU's USART2 |
//! | [`e2e`] | the upload tests' rig (example plan, its simulation, firmware in QEMU with the bus captured) and the tick-for-tick comparison |
//! | [`fault_proxy`] | a noisy cable: a pty proxy between `regrasp push` and the emulator that damages bytes both ways |
//! | [`monitor_rig`] | the execution monitor's QEMU rig: firmware, simulated bus, the monitored plan, the `regrasp` binary |
//!
//! The QEMU tests: `cargo test -p regrasp-tests` runs them all (`qemu_vectors`, the core's test
//! vectors on the emulated Cortex-M4F; `qemu_firmware`, the firmware boots and keeps time).
//! They need `qemu-system-arm` and the `thumbv7em-none-eabihf` target (`scripts/install-deps.sh`);
//! without them they fail, unless `REGRASP_SKIP_QEMU=1` is set.

pub mod binary;
pub mod compare;
pub mod e2e;
pub mod elf_size;
pub mod emulator;
pub mod fault_proxy;
pub mod firmware;
pub mod monitor_rig;
pub mod qemu;
pub mod report;
pub mod servo_bus;
pub mod servo_sim;
