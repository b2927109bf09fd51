/* Minimal Cortex-M3 startup for QEMU's lm3s6965evb: the vector table QEMU reads at address 0,
 * and a reset handler that lays out RAM (.data copied from flash, .bss zeroed) for main(). */
#include <stdint.h>

/* Provided by lm3s6965.ld. */
extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;

int main(void);

void Reset_Handler(void);
void Default_Handler(void);
void SysTick_Handler(void); /* main.c */

struct vector_table {
    uint32_t *initial_sp;
    void (*handlers[15])(void); /* Reset .. SysTick; no peripheral interrupt is used */
};

__attribute__((section(".isr_vector"), used))
static const struct vector_table vectors = {
    &_estack,
    {
        Reset_Handler,   /* Reset */
        Default_Handler, /* NMI */
        Default_Handler, /* HardFault */
        Default_Handler, /* MemManage */
        Default_Handler, /* BusFault */
        Default_Handler, /* UsageFault */
        0, 0, 0, 0,      /* reserved */
        Default_Handler, /* SVCall */
        Default_Handler, /* DebugMonitor */
        0,               /* reserved */
        Default_Handler, /* PendSV */
        SysTick_Handler, /* SysTick */
    },
};

void Reset_Handler(void)
{
    /* volatile keeps GCC from turning these loops into memcpy/memset calls, which a
     * -nostdlib link does not have. */
    volatile uint32_t *src = &_sidata;
    volatile uint32_t *dst = &_sdata;
    while (dst < &_edata) {
        *dst++ = *src++;
    }
    for (dst = &_sbss; dst < &_ebss; dst++) {
        *dst = 0;
    }
    (void)main();
    for (;;) {
    }
}

void Default_Handler(void)
{
    /* A fault: park here, where a debugger (qemu -s -S, gdb) finds it. */
    for (;;) {
    }
}
