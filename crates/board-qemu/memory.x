/* QEMU mps2-an386 / mps2-an500: ZBT SSRAM1 at 0x0 (code, 4 MiB), SSRAM2/3 at 0x20000000 (data, 4 MiB).
   The budget of a real board (256 KiB flash, 64 KiB RAM) is checked by scripts/board-qemu.sh, not
   imposed here, so an image over budget still runs and is measured. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
