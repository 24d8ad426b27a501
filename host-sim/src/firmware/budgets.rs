//! Every firmware image's limits, in one table ([`BUDGETS`]): flash, static RAM, the stack's
//! high-water mark and the instructions of the budgeted part of a step, each that of a real
//! part the application is meant for. The linker scripts (`firmware/memory-*.x`) give the
//! linker the flash lengths; everything else is checked here, naming the figure that is over.

use super::{App, Target};

/// Every image `embex firmware check` builds, with its budgets.
///
/// Instruction budgets assume a 168 MHz core at one instruction per cycle. The Cortex-M0 and
/// RISC-V images have none: soft-float explanation does not fit a 50 Hz loop there
/// (`docs/firmware.md` says how far it is).
pub const BUDGETS: [(App, Target, Budget); 8] = [
    // CartPole on a small Cortex-M4F part (64 KiB flash, 40 KiB RAM: 32 KiB of static data and
    // an 8 KiB stack; `memory-cartpole.x`). The whole explained step (act, DeepSHAP, exact
    // Shapley, TreeSHAP, sentence and frames) fits CartPole's 50 Hz loop: 3,360,000
    // instructions at worst, 3,000,000 on average; the action and its DeepSHAP explanation
    // within a tenth of it (300,000 at worst), so a step can be acted on and explained early
    // and the exact values follow.
    (
        App::Cartpole,
        Target::M4f,
        Budget {
            flash: 64 * 1024,
            ram: 32 * 1024,
            stack: 8 * 1024,
            insn: 300_000,
            insn_what: "act + DeepSHAP worst step",
            step: Some(StepBudget { mean: 3_000_000, max: 3_360_000 }),
        },
    ),
    // CartPole on the microbit's nRF51 (256 KiB of flash, 16 KiB of RAM), its RAM split into
    // 10 KiB of static data and a 6 KiB stack (cortex-m-rt puts the stack at the top of RAM,
    // growing towards the static data, so the two must add up to 16 KiB at most).
    (
        App::Cartpole,
        Target::M0,
        Budget {
            flash: 256 * 1024,
            ram: 10 * 1024,
            stack: 6 * 1024,
            insn: u64::MAX,
            insn_what: "act + DeepSHAP worst step",
            step: None,
        },
    ),
    // CartPole on RISC-V: the regions of `memory-riscv.x` (256 KiB for code and read-only data,
    // 64 KiB of static data, a 16 KiB stack), well inside an ESP32-C3-class part (4 MiB of
    // flash, 400 KiB of SRAM).
    (
        App::Cartpole,
        Target::Riscv32,
        Budget {
            flash: 256 * 1024,
            ram: 64 * 1024,
            stack: 16 * 1024,
            insn: u64::MAX,
            insn_what: "act + DeepSHAP worst step",
            step: None,
        },
    ),
    // Triage on a 256 KiB-flash Cortex-M4F part (`memory-triage.x`), 32 KiB of static data, a
    // 16 KiB stack, and for the worst mission second (both labels predicted, explained and
    // said) half a second: the models run once per mission second, and the other half is the
    // rest of the device's work.
    (
        App::Triage,
        Target::M4f,
        Budget {
            flash: 256 * 1024,
            ram: 32 * 1024,
            stack: 16 * 1024,
            insn: 84_000_000,
            insn_what: "worst mission second (both labels)",
            step: None,
        },
    ),
    // LunarLander on a 512 KiB-flash / 128 KiB-RAM Cortex-M4F part (the STM32F411 class,
    // `memory-lunar.x`), 96 KiB of static data and a 16 KiB stack; act + DeepSHAP of the worst
    // step within LunarLander's 50 Hz frame.
    (
        App::Lunarlander,
        Target::M4f,
        Budget {
            flash: 512 * 1024,
            ram: 96 * 1024,
            stack: 16 * 1024,
            insn: 3_360_000,
            insn_what: "act + DeepSHAP worst step",
            step: None,
        },
    ),
    // Exploration on a 256 KiB-flash / 64 KiB-RAM Cortex-M4F part (`memory-explore.x`), 32 KiB
    // of static data, a 16 KiB stack, and every decision (its planning and the moves and looks
    // since the last one) within 10 ms.
    (
        App::Explore,
        Target::M4f,
        Budget {
            flash: 256 * 1024,
            ram: 32 * 1024,
            stack: 16 * 1024,
            insn: 1_680_000,
            insn_what: "worst decision",
            step: None,
        },
    ),
    // The activations check on the LunarLander image's part (`memory-lunar.x`): two networks'
    // reference buffers and exact Shapley scratch in 96 KiB of static data, a 16 KiB stack. It
    // has no loop rate: each input is acted on and explained by both networks with DeepSHAP
    // and exact Shapley values (2 x 64 coalitions x 30 references of 719-parameter networks,
    // soft libm erf/expm1/log1p on every unit), 21.5 M instructions measured; the budget, 10%
    // above that, catches a regression.
    (
        App::Layers,
        Target::M4f,
        Budget {
            flash: 512 * 1024,
            ram: 96 * 1024,
            stack: 16 * 1024,
            insn: 23_600_000,
            insn_what: "worst input (both networks, DeepSHAP and exact Shapley)",
            step: None,
        },
    ),
    // The activations check on RISC-V (soft float), in `memory-riscv.x`'s regions as CartPole's
    // image; no instruction budget (soft float), as CartPole's there.
    (
        App::Layers,
        Target::Riscv32,
        Budget {
            flash: 256 * 1024,
            ram: 64 * 1024,
            stack: 16 * 1024,
            insn: u64::MAX,
            insn_what: "worst input (both networks, DeepSHAP and exact Shapley)",
            step: None,
        },
    ),
];

/// The budgets of `app` on `target` ([`BUDGETS`]); `None` for an image the check does not
/// build.
pub fn budget(app: App, target: Target) -> Option<Budget> {
    BUDGETS.iter().find(|(a, t, _)| (*a, *t) == (app, target)).map(|(_, _, b)| *b)
}

/// Limits one firmware application must stay within.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Budget {
    /// Bytes of flash: `.vector_table + .text + .rodata + .data`.
    pub flash: u64,
    /// Bytes of static RAM: `.data + .bss + .uninit`.
    pub ram: u64,
    /// Bytes of stack, high-water mark.
    pub stack: u64,
    /// Guest instructions of the budgeted part of a step (CartPole: act + DeepSHAP over the
    /// reference buffer, worst step); `u64::MAX` for none.
    pub insn: u64,
    /// What `insn` counts, as error messages name it.
    pub insn_what: &'static str,
    /// Instructions of the whole explained control step, if the application has a loop rate.
    pub step: Option<StepBudget>,
}

/// The whole explained step's instructions: mean over the episode and worst step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepBudget {
    /// Mean instructions per explained step.
    pub mean: u64,
    /// The worst explained step.
    pub max: u64,
}

impl Budget {
    /// The budget as one line: `flash=<B> ram=<B> stack=<B> insn=<n> (<what insn counts>)`
    /// and, with a step budget, `step_mean=<n> step_max=<n>`.
    pub fn line(&self) -> String {
        let step = self.step.map_or(String::new(), |s| format!(" step_mean={} step_max={}", s.mean, s.max));
        let insn = if self.insn == u64::MAX {
            String::new()
        } else {
            format!(" insn={} ({})", self.insn, self.insn_what)
        };
        format!("flash={} ram={} stack={}{insn}{step}", self.flash, self.ram, self.stack)
    }

    /// One line per figure over its budget (empty when all fit); `step` is the measured
    /// (mean, worst) of the whole explained step, checked when the budget has one.
    pub fn over(&self, flash: u64, ram: u64, stack: u64, insn: u64, step: (u64, u64)) -> Vec<String> {
        let (mean_max, worst_max) = self.step.map_or((u64::MAX, u64::MAX), |s| (s.mean, s.max));
        [
            ("flash", flash, self.flash, "B"),
            ("static RAM", ram, self.ram, "B"),
            ("stack high-water mark", stack, self.stack, "B"),
            (self.insn_what, insn, self.insn, "instructions"),
            ("the mean explained step", step.0, mean_max, "instructions"),
            ("the worst explained step", step.1, worst_max, "instructions"),
        ]
        .into_iter()
        .filter(|(_, have, max, _)| have > max)
        .map(|(what, have, max, unit)| format!("{what} is {have} {unit}, over the budget of {max} {unit}"))
        .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::{App, BUDGETS, Target, budget};

    #[test]
    fn budget_names_every_figure_over_it() {
        let cartpole = budget(App::Cartpole, Target::M4f).unwrap();
        let fits = (3_000_000, 3_360_000);
        assert!(cartpole.over(65_536, 32_768, 8_192, 300_000, fits).is_empty());
        let over = cartpole.over(65_537, 32_768, 9_000, 300_001, (3_000_001, 3_360_001));
        assert_eq!(
            over,
            [
                "flash is 65537 B, over the budget of 65536 B",
                "stack high-water mark is 9000 B, over the budget of 8192 B",
                "act + DeepSHAP worst step is 300001 instructions, over the budget of 300000 instructions",
                "the mean explained step is 3000001 instructions, over the budget of 3000000 instructions",
                "the worst explained step is 3360001 instructions, over the budget of 3360000 instructions",
            ]
        );
        assert_eq!(
            cartpole.over(0, 40_000, 0, 0, (0, 0)),
            ["static RAM is 40000 B, over the budget of 32768 B"]
        );
        // An application without a loop rate has no step budget.
        let triage = budget(App::Triage, Target::M4f).unwrap();
        assert!(triage.over(0, 0, 0, 0, (u64::MAX, u64::MAX)).is_empty());
    }

    /// One row per image: a second row for the same application and target would never be
    /// read.
    #[test]
    fn every_image_has_one_row() {
        for (i, (app, target, _)) in BUDGETS.iter().enumerate() {
            assert!(!BUDGETS[..i].iter().any(|(a, t, _)| (a, t) == (app, target)), "{app:?} on {target}");
        }
    }
}
