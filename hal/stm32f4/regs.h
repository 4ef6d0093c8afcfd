/*
 * STM32F405/407 and Cortex-M4 registers: only what the board port uses
 * (RM0090, PM0214). No vendor headers.
 */
#ifndef PLUMB_STM32F4_REGS_H
#define PLUMB_STM32F4_REGS_H

#include <stddef.h>
#include <stdint.h>

#ifdef PLUMB_REGS_MODEL
/* Host test of a driver against a behavioural device model (tests/devices/,
 * e.g. bxcan_model.h): the core and RCC words go to the model's table, the
 * NVIC priority bytes and the GPIO blocks to the model's arrays, CAN1 to
 * can1_rd / can1_wr below. Never in a board build. */
volatile uint32_t *plumb_model_reg32(uint32_t addr);
extern volatile uint8_t plumb_model_nvic_ipr[96];
#define REG32(addr) (*plumb_model_reg32((uint32_t)(addr)))
#else
#define REG32(addr) (*(volatile uint32_t *)(addr))
#endif

/* ---- Cortex-M4 core --------------------------------------------------- */
typedef struct {
    volatile uint32_t CTRL, LOAD, VAL, CALIB;
} systick_t;
#define SYSTICK ((systick_t *)0xE000E010u)
#define SYSTICK_ENABLE (1u << 0)
#define SYSTICK_TICKINT (1u << 1)
#define SYSTICK_CLKSOURCE (1u << 2) /* processor clock */

typedef struct {
    volatile uint32_t CPUID, ICSR, VTOR, AIRCR, SCR, CCR;
    volatile uint8_t SHPR[12];
    volatile uint32_t SHCSR, CFSR, HFSR, DFSR, MMFAR, BFAR, AFSR;
} scb_t;
#define SCB ((scb_t *)0xE000ED00u)
#define SCB_CPACR REG32(0xE000ED88u)
#define SCB_AIRCR_VECTKEY (0x05FAu << 16)
#define SCB_AIRCR_SYSRESETREQ (1u << 2)

#define NVIC_ISER(n) REG32(0xE000E100u + 4u * (n))
#define NVIC_ICER(n) REG32(0xE000E180u + 4u * (n))
#define NVIC_ISPR(n) REG32(0xE000E200u + 4u * (n))
#ifdef PLUMB_REGS_MODEL
#define NVIC_IPR plumb_model_nvic_ipr
#else
#define NVIC_IPR ((volatile uint8_t *)0xE000E400u)
#endif
/* An interrupt's register (n of the above) and its bit there. */
#define NVIC_WORD(irq) ((uint32_t)(irq) / 32u)
#define NVIC_BIT(irq) ((uint32_t)1u << ((uint32_t)(irq) % 32u))

#define DWT_CTRL REG32(0xE0001000u)
#define DWT_CYCCNT REG32(0xE0001004u)
#define DEMCR REG32(0xE000EDFCu)
#define DEMCR_TRCENA (1u << 24)

/* ---- IRQ numbers ------------------------------------------------------ */
enum {
    IRQ_EXTI0 = 6,
    IRQ_CAN1_TX = 19,
    IRQ_CAN1_RX0 = 20,
    IRQ_CAN1_SCE = 22,
    IRQ_TIM2 = 28,
    IRQ_USART1 = 37,
    IRQ_USART2 = 38,
    IRQ_COUNT = 82
};

/* ---- RCC, FLASH, PWR -------------------------------------------------- */
#define RCC_BASE 0x40023800u
#define RCC_CR REG32(RCC_BASE + 0x00u)
#define RCC_PLLCFGR REG32(RCC_BASE + 0x04u)
#define RCC_CFGR REG32(RCC_BASE + 0x08u)
#define RCC_AHB1ENR REG32(RCC_BASE + 0x30u)
#define RCC_APB1ENR REG32(RCC_BASE + 0x40u)
#define RCC_APB2ENR REG32(RCC_BASE + 0x44u)
#define RCC_CSR REG32(RCC_BASE + 0x74u)
#define RCC_CR_HSEON (1u << 16)
#define RCC_CR_HSERDY (1u << 17)
#define RCC_CR_PLLON (1u << 24)
#define RCC_CR_PLLRDY (1u << 25)
#define RCC_CSR_RMVF (1u << 24)
#define RCC_CSR_IWDGRSTF (1u << 29)

#define FLASH_BASE_R 0x40023C00u
#define FLASH_ACR REG32(FLASH_BASE_R + 0x00u)
#define FLASH_KEYR REG32(FLASH_BASE_R + 0x04u)
#define FLASH_SR REG32(FLASH_BASE_R + 0x0Cu)
#define FLASH_CR REG32(FLASH_BASE_R + 0x10u)
#define FLASH_SR_BSY (1u << 16)
#define FLASH_CR_PG (1u << 0)
#define FLASH_CR_SER (1u << 1)
#define FLASH_CR_SNB_SHIFT 3
#define FLASH_CR_PSIZE_X32 (2u << 8)
#define FLASH_CR_STRT (1u << 16)
#define FLASH_CR_LOCK (1u << 31)

/* ---- GPIO ------------------------------------------------------------- */
typedef struct {
    volatile uint32_t MODER, OTYPER, OSPEEDR, PUPDR, IDR, ODR, BSRR, LCKR, AFR[2];
} gpio_t;
#ifdef PLUMB_REGS_MODEL
extern gpio_t plumb_model_gpio[4]; /* the test defines them */
#define GPIOA (&plumb_model_gpio[0])
#define GPIOB (&plumb_model_gpio[1])
#define GPIOC (&plumb_model_gpio[2])
#define GPIOD (&plumb_model_gpio[3])
#else
#define GPIOA ((gpio_t *)0x40020000u)
#define GPIOB ((gpio_t *)0x40020400u)
#define GPIOC ((gpio_t *)0x40020800u)
#define GPIOD ((gpio_t *)0x40020C00u)
#endif

/* ---- USART ------------------------------------------------------------ */
typedef struct {
    volatile uint32_t SR, DR, BRR, CR1, CR2, CR3, GTPR;
} usart_t;
#define USART1 ((usart_t *)0x40011000u)
#define USART2 ((usart_t *)0x40004400u)
#define USART_SR_RXNE (1u << 5)
#define USART_SR_TXE (1u << 7)
#define USART_SR_ORE (1u << 3)
#define USART_CR1_RE (1u << 2)
#define USART_CR1_TE (1u << 3)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_UE ((uint32_t)1u << 13)

/* ---- TIM2 ------------------------------------------------------------- */
typedef struct {
    volatile uint32_t CR1, CR2, SMCR, DIER, SR, EGR, CCMR1, CCMR2, CCER, CNT, PSC, ARR;
} tim_t;
#define TIM2 ((tim_t *)0x40000000u)

/* ---- SPI1, EXTI, SYSCFG ----------------------------------------------- */
typedef struct {
    volatile uint32_t CR1, CR2, SR, DR;
} spi_t;
#define SPI1 ((spi_t *)0x40013000u)
#define SPI_SR_RXNE (1u << 0)
#define SPI_SR_TXE (1u << 1)
#define SPI_SR_BSY (1u << 7)

#define EXTI_IMR REG32(0x40013C00u)
#define EXTI_FTSR REG32(0x40013C0Cu)
#define EXTI_PR REG32(0x40013C14u)
#define SYSCFG_EXTICR1 REG32(0x40013808u)

/* ---- bxCAN ------------------------------------------------------------ */
typedef struct {
    volatile uint32_t TIR, TDTR, TDLR, TDHR;
} can_tx_t;
typedef struct {
    volatile uint32_t RIR, RDTR, RDLR, RDHR;
} can_rx_t;
typedef struct {
    volatile uint32_t MCR, MSR, TSR, RF0R, RF1R, IER, ESR, BTR;
    uint32_t reserved0[88];
    can_tx_t TX[3];
    can_rx_t RX[2];
    uint32_t reserved1[12];
    volatile uint32_t FMR, FM1R;
    uint32_t reserved2;
    volatile uint32_t FS1R;
    uint32_t reserved3;
    volatile uint32_t FFA1R;
    uint32_t reserved4;
    volatile uint32_t FA1R;
    uint32_t reserved5[8];
    struct { volatile uint32_t FR1, FR2; } FB[28];
} can_t;
#define CAN1_BASE 0x40006400u
/* Register offsets (RM0090 32.9.5; the driver reads and writes CAN1 by
 * offset, so a host test can put tests/devices/bxcan_model.c behind it),
 * checked against the struct above. */
#define CAN_O_MCR 0x000u
#define CAN_O_MSR 0x004u
#define CAN_O_TSR 0x008u
#define CAN_O_RF0R 0x00Cu
#define CAN_O_IER 0x014u
#define CAN_O_ESR 0x018u
#define CAN_O_BTR 0x01Cu
#define CAN_O_TX(mb) (0x180u + ((mb) * 0x10u)) /* mailbox 0..2: TIR, TDTR, TDLR, TDHR */
#define CAN_O_TIR 0x0u
#define CAN_O_TDTR 0x4u
#define CAN_O_TDLR 0x8u
#define CAN_O_TDHR 0xCu
#define CAN_O_RI0R 0x1B0u
#define CAN_O_RDT0R 0x1B4u
#define CAN_O_RDL0R 0x1B8u
#define CAN_O_RDH0R 0x1BCu
#define CAN_O_FMR 0x200u
#define CAN_O_FM1R 0x204u
#define CAN_O_FS1R 0x20Cu
#define CAN_O_FFA1R 0x214u
#define CAN_O_FA1R 0x21Cu
#define CAN_O_F0R1 0x240u
#define CAN_O_F0R2 0x244u
_Static_assert((uint32_t)offsetof(can_t, ESR) == CAN_O_ESR && (uint32_t)offsetof(can_t, TX) == CAN_O_TX(0u) &&
                   (uint32_t)offsetof(can_t, RX) == CAN_O_RI0R && (uint32_t)offsetof(can_t, FMR) == CAN_O_FMR &&
                   (uint32_t)offsetof(can_t, FA1R) == CAN_O_FA1R && (uint32_t)offsetof(can_t, FB) == CAN_O_F0R1,
               "can_t matches RM0090's register map");
#ifdef PLUMB_REGS_MODEL
uint32_t bxcan_model_rd(uint32_t off);
void bxcan_model_wr(uint32_t off, uint32_t v);
static inline uint32_t can1_rd(uint32_t off) { return bxcan_model_rd(off); }
static inline void can1_wr(uint32_t off, uint32_t v) { bxcan_model_wr(off, v); }
#else
static inline uint32_t can1_rd(uint32_t off) { return REG32(CAN1_BASE + off); }
static inline void can1_wr(uint32_t off, uint32_t v) { REG32(CAN1_BASE + off) = v; }
#endif
#define CAN_MCR_INRQ (1u << 0)
#define CAN_MCR_SLEEP (1u << 1)
#define CAN_MCR_TXFP (1u << 2)
#define CAN_MCR_ABOM (1u << 6)
#define CAN_MSR_INAK (1u << 0)
#define CAN_TSR_TME0 (1u << 26)
#define CAN_TSR_TME_ALL (7u << 26)
#define CAN_RF0R_FMP0 (3u << 0)
#define CAN_RF0R_FOVR0 (1u << 4)
#define CAN_RF0R_RFOM0 (1u << 5)
#define CAN_IER_TMEIE (1u << 0)
#define CAN_IER_FMPIE0 (1u << 1)
#define CAN_IER_FOVIE0 (1u << 3)
#define CAN_IER_BOFIE ((uint32_t)1u << 10)
#define CAN_IER_ERRIE ((uint32_t)1u << 15)
#define CAN_ESR_EPVF (1u << 1)
#define CAN_ESR_BOFF (1u << 2)
#define CAN_TIR_TXRQ (1u << 0)

/* ---- IWDG ------------------------------------------------------------- */
#define IWDG_KR REG32(0x40003000u)
#define IWDG_PR REG32(0x40003004u)
#define IWDG_RLR REG32(0x40003008u)

#endif /* PLUMB_STM32F4_REGS_H */
