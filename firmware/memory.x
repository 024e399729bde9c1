/* Memory of the target part, laid onto QEMU's mps2-an386 (Cortex-M4).
 *
 * QEMU's AN386 model (hw/arm/mps2.c) maps ZBT SSRAM1 (4 MiB) at 0x0000_0000, where the
 * vector table and code go, and ZBT SSRAM2&3 (4 MiB) at 0x2000_0000 for data. We give the
 * linker only what the positioner's microcontroller has: 256 KiB of flash and 64 KiB of RAM,
 * so a firmware that outgrows the part fails to link. The stack is the top of RAM.
 */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 256K
  RAM   : ORIGIN = 0x20000000, LENGTH = 64K
}
