/* STM32F405RG (and QEMU's netduinoplus2, which models the same chip). */
MEMORY
{
  /* 1 MiB of flash; QEMU's -kernel loads the ELF here and aliases it at 0x0 for the reset. */
  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
  /* The 128 KiB of main SRAM (SRAM1 112 KiB + SRAM2 16 KiB, contiguous): data, bss and stack. */
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
  /* 64 KiB of core-coupled memory: not reachable by DMA. The real board keeps the execution
     monitor's state here (section .ccmram below). */
  CCMRAM : ORIGIN = 0x10000000, LENGTH = 64K
}

/* The execution monitor's working set (mcu/src/monitor.rs, `take_monitor`) on the real board:
   core-coupled RAM, 0x10000000, reachable by the core only (no DMA uses it). NOLOAD: neither
   zeroed nor copied at boot; the firmware writes it in place. QEMU's netduinoplus2 does not map
   the CCM (QEMU 7.2), so the QEMU board keeps the monitor in RAM's .uninit and this section
   stays empty there. Inserted after .got, the last section, so that cortex-m-rt's
   `_stack_end`/`__sheap` (the location counter after .uninit) stay at the end of RAM's
   statics: inserted after .uninit, they followed it into the CCM. */
SECTIONS
{
  .ccmram (NOLOAD) : ALIGN(8)
  {
    *(.ccmram .ccmram.*);
    . = ALIGN(8);
  } > CCMRAM
}
INSERT AFTER .got;
