/*
 * startup.c: the smallest start-up that runs one flatctl self-test on a Cortex-M4F under
 * QEMU's mps2-an386 board and reports the result through ARM semihosting.
 *
 * Reset_Handler: enables the FPU (CPACR, before any floating-point instruction), copies
 * .data from its load address in code memory, zeroes .bss, paints the free stack with a
 * pattern, calls TARGET_SELFTEST(), and prints one line on the host's stdout
 *
 *     flatctl-target: <label> result <n> stack <bytes>
 *
 * (n = 0: every test vector passed; bytes: the stack's high-water mark during the
 * self-test, harness included) before ending QEMU with SYS_EXIT: exit status 0 when
 * n == 0, 1 otherwise. A fault prints "flatctl-target: <label> fault <exception number>"
 * and ends QEMU with status 1.
 *
 * Built with -DTARGET_SELFTEST=<function> (int f(void)) and -DTARGET_LABEL="<text>".
 * Semihosting: SYS_WRITE0 (0x04, r1 = a NUL-terminated string) and SYS_EXIT (0x18,
 * r1 = ADP_Stopped_ApplicationExit for success, ADP_Stopped_RunTimeErrorUnknown
 * otherwise), both through "bkpt 0xAB" as the Arm semihosting specification gives
 * for M-profile cores; QEMU needs -semihosting-config enable=on.
 */
#include <stdint.h>

#ifndef TARGET_SELFTEST
#error "build with -DTARGET_SELFTEST=<the self-test function>"
#endif
#ifndef TARGET_LABEL
#define TARGET_LABEL "selftest"
#endif

int TARGET_SELFTEST(void);

/* From the linker script (mps2-an386.ld). */
extern uint32_t __data_load__[];
extern uint32_t __data_start__[];
extern uint32_t __data_end__[];
extern uint32_t __bss_start__[];
extern uint32_t __bss_end__[];
extern uint32_t __stack_top__[];

#define SYS_WRITE0 0x04u
#define SYS_EXIT 0x18u
#define ADP_STOPPED_APPLICATION_EXIT 0x20026u
#define ADP_STOPPED_RUNTIME_ERROR_UNKNOWN 0x20023u

#define CPACR (*(volatile uint32_t *)0xE000ED88u)
#define STACK_PAINT 0xC5C5C5C5u

void Reset_Handler(void);
void Fault_Handler(void);

/* One semihosting call: operation in r0, argument in r1, result in r0. */
static uint32_t semihost(uint32_t op, uintptr_t arg)
{
  register uint32_t r0 __asm__("r0") = op;
  register uintptr_t r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

static void write0(const char *text)
{
  (void)semihost(SYS_WRITE0, (uintptr_t)text);
}

/* Decimal text of n (negative values too) into buf (at least 12 bytes). */
static const char *decimal(long n, char *buf)
{
  char *p = buf + 11;
  unsigned long m = n < 0 ? 0ul - (unsigned long)n : (unsigned long)n;
  *p = '\0';
  do {
    *--p = (char)('0' + (int)(m % 10u));
    m /= 10u;
  } while (m != 0u);
  if (n < 0) *--p = '-';
  return p;
}

static void __attribute__((noreturn)) finish(int ok)
{
  (void)semihost(SYS_EXIT, ok ? ADP_STOPPED_APPLICATION_EXIT : ADP_STOPPED_RUNTIME_ERROR_UNKNOWN);
  for (;;) {
  }
}

static uintptr_t stack_pointer(void)
{
  uintptr_t sp;
  __asm__ volatile("mov %0, sp" : "=r"(sp));
  return sp;
}

void Reset_Handler(void)
{
  uint32_t *src, *dst, *limit;
  char buf[12];
  int result;
  uintptr_t used;

  /* Full access to CP10 and CP11 (the FPU) before any floating-point instruction. */
  CPACR |= (0xFu << 20);
  __asm__ volatile("dsb\n\tisb" ::: "memory");

  /* Volatile stores: the compiler must not turn these loops into memcpy/memset calls,
     which would put library code in the baseline image that the controller would then
     appear to get for free. */
  for (src = __data_load__, dst = __data_start__; dst < __data_end__;) {
    *(volatile uint32_t *)dst++ = *src++;
  }
  for (dst = __bss_start__; dst < __bss_end__;) *(volatile uint32_t *)dst++ = 0u;

  /* Paint the free stack (from the end of .bss up to a little below the current stack
     pointer) so that the high-water mark can be read after the self-test. */
  limit = (uint32_t *)(stack_pointer() - 256u);
  for (dst = __bss_end__; dst < limit; ++dst) *(volatile uint32_t *)dst = STACK_PAINT;

  result = TARGET_SELFTEST();

  for (dst = __bss_end__; dst < limit && *(volatile uint32_t *)dst == STACK_PAINT;) ++dst;
  used = (uintptr_t)__stack_top__ - (uintptr_t)dst;

  write0("flatctl-target: " TARGET_LABEL " result ");
  write0(decimal(result, buf));
  write0(" stack ");
  write0(decimal((long)used, buf));
  write0("\n");
  finish(result == 0);
}

/* Every exception but reset: print its number (IPSR) and stop with failure. */
void Fault_Handler(void)
{
  uint32_t ipsr;
  char buf[12];
  __asm__ volatile("mrs %0, ipsr" : "=r"(ipsr));
  write0("flatctl-target: " TARGET_LABEL " fault ");
  write0(decimal((long)(ipsr & 0x1FFu), buf));
  write0("\n");
  finish(0);
}

/* The Cortex-M vector table: initial stack pointer, then the 15 system exceptions (no
   interrupt is enabled, so no device vectors are needed). */
typedef void (*handler_t)(void);
typedef struct {
  uint32_t *stack_top;
  handler_t handlers[15];
} vector_table_t;

__attribute__((section(".vectors"), used)) static const vector_table_t vector_table = {
  __stack_top__,
  {
    Reset_Handler, /* 1 reset */
    Fault_Handler, /* 2 NMI */
    Fault_Handler, /* 3 HardFault */
    Fault_Handler, /* 4 MemManage */
    Fault_Handler, /* 5 BusFault */
    Fault_Handler, /* 6 UsageFault */
    0, 0, 0, 0,    /* 7-10 reserved */
    Fault_Handler, /* 11 SVCall */
    Fault_Handler, /* 12 DebugMonitor */
    0,             /* 13 reserved */
    Fault_Handler, /* 14 PendSV */
    Fault_Handler  /* 15 SysTick */
  }
};
