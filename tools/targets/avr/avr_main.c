/*
 * avr_main.c: runs one flatctl self-test on an AVR (ATmega2560) under simavr and
 * reports the result on USART0, which simavr copies to its console (stderr):
 *
 *     flatctl-target: <label> result <n> stack <bytes>
 *
 * n = 0: every test vector passed; bytes: the stack's high-water mark during the
 * self-test (harness included). The program then waits for the last byte to leave the
 * USART and sleeps with interrupts disabled, which ends simavr ("sleeping with
 * interrupts off, quitting gracefully"); simavr's own exit status does not carry the
 * result, the line does.
 *
 * Built with -DTARGET_SELFTEST=<function> (int f(void)) and -DTARGET_LABEL="<text>".
 */
#include <stdint.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>

#ifndef TARGET_SELFTEST
#error "build with -DTARGET_SELFTEST=<the self-test function>"
#endif
#ifndef TARGET_LABEL
#define TARGET_LABEL "selftest"
#endif

#define STACK_PAINT 0xC5u

int TARGET_SELFTEST(void);

/* From avr-libc's linker scripts: the first free byte after .data, .bss and .noinit. */
extern uint8_t __heap_start;

static void uart_init(void)
{
  UBRR0 = 0u;                             /* baud rate: irrelevant in simavr */
  UCSR0C = (uint8_t)(3u << UCSZ00);       /* 8 data bits, no parity, 1 stop bit */
  UCSR0B = (uint8_t)(1u << TXEN0);
}

static void uart_put(char c)
{
  while (!(UCSR0A & (1u << UDRE0))) {
  }
  UCSR0A |= (uint8_t)(1u << TXC0);        /* clear "transmit complete" (write one) */
  UDR0 = (uint8_t)c;
}

static void uart_text(const char *text)
{
  while (*text) uart_put(*text++);
}

/* Decimal text of n into buf (at least 12 bytes). */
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

int main(void)
{
  volatile uint8_t *p;
  uint8_t *limit = (uint8_t *)(SP - 64u);
  char buf[12];
  int result;

  /* Paint the free RAM between the static data and (a little below) the stack. */
  for (p = &__heap_start; p < limit; ++p) *p = STACK_PAINT;

  uart_init();
  result = TARGET_SELFTEST();

  for (p = &__heap_start; p < limit && *p == STACK_PAINT;) ++p;

  uart_text("flatctl-target: " TARGET_LABEL " result ");
  uart_text(decimal(result, buf));
  uart_text(" stack ");
  uart_text(decimal((long)(RAMEND + 1u - (uintptr_t)p), buf));
  uart_text("\n");
  while (!(UCSR0A & (1u << TXC0))) {      /* the last byte has left the USART */
  }

  cli();
  sleep_enable();
  sleep_cpu();
  for (;;) {
  }
}
