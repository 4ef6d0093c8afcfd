/*
 * Reset, vector table and fault handlers of the STM32F405/407 (no vendor
 * startup): copy .data and .ramfunc (the RAM-resident code, see
 * stm32f405.ld), zero .bss and .ccm, enable the FPU before any float code,
 * copy the vector table to RAM and point VTOR at it (so that no exception
 * entry reads the flash while it is erased), set up the clocks, call main().
 */
#include <stdint.h>

#include "board.h"
#include "regs.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _sccm, _eccm, _estack;
extern uint32_t _siramfunc, _sramfunc, _eramfunc;
int main(void);
void Reset_Handler(void);
void Default_Handler(void);
void HardFault_Handler(void);
void fault_capture(const uint32_t *frame, uint32_t exc_return);
static void vectors_to_ram(void);

void Reset_Handler(void)
{
    /* FPU first: CP10/CP11 full access (the C code below may use it). */
    SCB_CPACR |= (0xFu << 20);
    __asm volatile("dsb\n isb");
    /* .ramfunc first, with volatile accesses so that the compiler cannot turn
     * the loop into a call to memcpy: memcpy itself lives in .ramfunc (and
     * the .data/.bss loops below may become memcpy/memset calls) */
    volatile uint32_t *r = &_sramfunc, *l = &_siramfunc;
    while (r < &_eramfunc) {
        *r = *l;
        r++;
        l++;
    }
    uint32_t *src = &_sidata, *dst = &_sdata;
    while (dst < &_edata) {
        *dst = *src;
        dst++;
        src++;
    }
    dst = &_sbss;
    while (dst < &_ebss) {
        *dst = 0;
        dst++;
    }
    dst = &_sccm;
    while (dst < &_eccm) {
        *dst = 0;
        dst++;
    }
    vectors_to_ram();
    clock_init();
    (void)main();
    for (;;) {}
}

void Default_Handler(void)
{
    for (;;) {}
}

/* HardFault: hand the stacked frame to fault.c, which records it in the
 * no-init area and resets. Naked: no prologue may touch the stack first. */
__attribute__((naked)) void HardFault_Handler(void)
{
    __asm volatile(
        "tst lr, #4\n"
        "ite eq\n"
        "mrseq r0, msp\n"
        "mrsne r0, psp\n"
        "mov r1, lr\n"
        "b fault_capture\n");
}

#define WEAK_ALIAS __attribute__((weak, alias("Default_Handler")))
void NMI_Handler(void) WEAK_ALIAS;
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmissing-prototypes"
void MemManage_Handler(void) __attribute__((weak, alias("HardFault_Handler")));
void BusFault_Handler(void) __attribute__((weak, alias("HardFault_Handler")));
void UsageFault_Handler(void) __attribute__((weak, alias("HardFault_Handler")));
void SVC_Handler(void) WEAK_ALIAS;
void DebugMon_Handler(void) WEAK_ALIAS;
void PendSV_Handler(void) WEAK_ALIAS;
void SysTick_Handler(void) WEAK_ALIAS;
void EXTI0_IRQHandler(void) WEAK_ALIAS;
void CAN1_TX_IRQHandler(void) WEAK_ALIAS;
void CAN1_RX0_IRQHandler(void) WEAK_ALIAS;
void CAN1_SCE_IRQHandler(void) WEAK_ALIAS;
void TIM2_IRQHandler(void) WEAK_ALIAS;
void USART1_IRQHandler(void) WEAK_ALIAS;
void USART2_IRQHandler(void) WEAK_ALIAS;

typedef void (*vector)(void);
/* Every IRQ not named below goes to Default_Handler (the range first, then
 * the named entries override it). */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Woverride-init"
__attribute__((section(".isr_vector"), used)) static const vector vectors[16 + IRQ_COUNT] = {
    [7 ... 16 + IRQ_COUNT - 1] = Default_Handler,
    [0] = (vector)(uintptr_t)&_estack,
    [1] = Reset_Handler,
    [2] = NMI_Handler,
    [3] = HardFault_Handler,
    [4] = MemManage_Handler,
    [5] = BusFault_Handler,
    [6] = UsageFault_Handler,
    [11] = SVC_Handler,
    [12] = DebugMon_Handler,
    [14] = PendSV_Handler,
    [15] = SysTick_Handler,
    [16 + IRQ_EXTI0] = EXTI0_IRQHandler,
    [16 + IRQ_CAN1_TX] = CAN1_TX_IRQHandler,
    [16 + IRQ_CAN1_RX0] = CAN1_RX0_IRQHandler,
    [16 + IRQ_CAN1_SCE] = CAN1_SCE_IRQHandler,
    [16 + IRQ_TIM2] = TIM2_IRQHandler,
    [16 + IRQ_USART1] = USART1_IRQHandler,
    [16 + IRQ_USART2] = USART2_IRQHandler,
};
#pragma GCC diagnostic pop

/* The vector table in RAM: VTOR needs it aligned to its size rounded up to
 * a power of two (98 entries -> 128 words, 512 bytes; PM0214 4.4.4). */
static vector ram_vectors[16 + IRQ_COUNT] __attribute__((aligned(512)));

static void vectors_to_ram(void)
{
    volatile vector *r = ram_vectors; /* not memcpy (in .ramfunc, copied just before: fine, but keep it plain) */
    for (unsigned i = 0; i < 16u + IRQ_COUNT; i++) { r[i] = vectors[i]; }
    SCB->VTOR = (uint32_t)(uintptr_t)ram_vectors;
    __asm volatile("dsb\n isb" ::: "memory");
}
