/*
 * stub.c: a self-test that tests nothing. Linked alone with startup.c it gives the
 * firmware baseline (start-up, semihosting, the vector table); linked with a
 * controller's entry points kept (-Wl,--undefined=...) it gives the controller's own
 * footprint, libm pieces included, without its test vectors.
 */
int flatctl_stub_selftest(void);

int flatctl_stub_selftest(void)
{
  return 0;
}
