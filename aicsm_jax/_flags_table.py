"""Written by python -m aicsm_jax.experiments.flag_table; do not edit."""

TABLE = {
    "learner_config": [
        {
            "name": "learner",
            "kind": "choices",
            "choices": ["active", "random", "dasilva"],
            "doc": '``"active"`` (Algorithm 2), ``"random"`` or ``"dasilva"``.',
            "default": "active",
        },
        {
            "name": "n_updates",
            "kind": "int",
            "doc": "budget of policy updates, the initial PoWER run on tau0 included.",
            "default": 40,
        },
        {
            "name": "n_init_updates",
            "kind": "int",
            "doc": "PoWER updates on tau0 before the loop (thesis: 6 / 5 "
            "until converged; a fixed count keeps the program one "
            "compiled loop).",
            "default": 6,
        },
        {
            "name": "delta",
            "kind": "int",
            "doc": "PoWER updates per selected task (thesis: 2).",
            "default": 2,
        },
        {
            "name": "dasilva_task_updates",
            "kind": "int",
            "doc": 'PoWER updates per task for ``"dasilva"``.',
            "default": 6,
        },
        {
            "name": "c_d",
            "kind": "float",
            "doc": "similarity constant of eq. (38), per task unit "
            "squared (thesis -0.1).",
            "default": -0.1,
        },
        {
            "name": "eisp_variant",
            "kind": "choices",
            "choices": ["as_written", "candidate"],
            "doc": 'eq. (38) ``"as_written"`` (Delta R(tau), the default) '
            'or ``"candidate"`` (Delta R(tau_c)); '
            "docs/thesis_ambiguities.md.",
            "default": "as_written",
        },
        {
            "name": "n_rollouts",
            "kind": "int",
            "doc": "PoWER rollouts per update (N of Algorithm 1).",
            "default": 10,
        },
        {
            "name": "n_best",
            "kind": "int",
            "doc": "PoWER importance sampler: best n of the rollouts it ranks.",
            "default": 3,
            "shown": "min(n_rollouts, 3)",
        },
        {
            "name": "power_reuse",
            "kind": "bool",
            "doc": "the sampler ranks all rollouts of the current task's "
            "block (True) or only the current update's N (False; "
            "``power.PowerConfig``).",
            "default": True,
        },
        {
            "name": "policy_search",
            "kind": "choices",
            "choices": ["power", "sep_cma_es", "cma_es", "pgpe"],
            "doc": "the policy search of every update, one of "
            '``policy_search.NAMES``: ``"power"`` (Algorithm 1) or '
            'an evolution strategy of evosax (``"sep_cma_es"``, '
            '``"cma_es"``, ``"pgpe"``), which samples '
            "``n_rollouts`` per update from ``sigma_scale`` times "
            "the task's exploration std; ``n_best``, "
            "``power_reuse`` and ``sigma_decay`` are PoWER's "
            "alone.",
            "default": "power",
        },
        {
            "name": "sigma_scale",
            "kind": "float",
            "doc": "multiplies the task's ``exploration_std()``.",
            "default": 1.0,
        },
        {
            "name": "sigma_decay",
            "kind": "float",
            "doc": "PoWER exploration decay per update (1 = fixed).",
            "default": 1.0,
        },
        {
            "name": "csm_kernel",
            "kind": "choices",
            "choices": ["gpdmp", "rbf"],
            "doc": '``"gpdmp"`` (squared dot product) or ``"rbf"``.',
            "default": "gpdmp",
        },
        {
            "name": "csm_selection",
            "kind": "choices",
            "choices": ["regions", "all"],
            "doc": '``"regions"`` (most recent of each region) or '
            '``"all"``; ``None`` picks the thesis\'s choice for '
            "the learner (regions, and all for da Silva).",
            "default": None,
        },
        {
            "name": "n_regions",
            "kind": "int",
            "doc": 'regions of the task range for ``"regions"`` (thesis: 3).',
            "default": 3,
        },
        {
            "name": "fit_csm_hyper",
            "kind": "bool",
            "doc": "fit the CSM GP's hyper-parameters by evidence each refit.",
            "default": False,
        },
        {
            "name": "lr_model",
            "kind": "choices",
            "choices": ["exponential", "exponential_c0", "logistic"],
            "doc": '``"exponential"`` (eq. 34), ``"exponential_c0"`` (eq. '
            "45: the asymptote fixed at 0, the best eq. (44) "
            'reward) or ``"logistic"`` (eq. 43 on eq. (41) '
            "rewards).",
            "default": "exponential",
        },
        {
            "name": "gp_steps",
            "kind": "int",
            "doc": "Adam steps of each reward-GP evidence fit.",
            "default": 300,
        },
        {
            "name": "gp_restarts",
            "kind": "int",
            "doc": "random restarts of each reward-GP fit (da Silva's GP too).",
            "default": 16,
        },
        {
            "name": "gp_learning_rate",
            "kind": "float",
            "doc": "Adam's initial step of the reward-GP fit (log units).",
            "default": 0.2,
        },
        {
            "name": "gp_init_lengthscale",
            "kind": "float",
            "doc": "the reward-GP fit's starting lengthscale, in the "
            "scaled inputs ([-1, 1]): restart 0's, and the centre "
            "of the others' (docs/design.md says how the start was "
            "chosen).",
            "default": 0.3,
        },
        {
            "name": "gp_init_noise",
            "kind": "float",
            "doc": "the reward-GP fit's starting white-noise variance, in "
            "the normalised targets (with ``gp_normalize``).",
            "default": 0.1,
        },
        {
            "name": "gp_polish_steps",
            "kind": "int",
            "doc": "L-BFGS steps after each restart's Adam run "
            "(``gp.GPConfig.polish_steps``); 0, see there.",
            "default": 0,
        },
        {
            "name": "gp_low_noise_restarts",
            "kind": "int",
            "doc": "extra reward-GP restarts started at low noise "
            "(``gp.GPConfig.low_noise_restarts``), for an evidence "
            "optimum at the noise bound that the ordinary restarts "
            "miss (docs/design.md); 0 = none.",
            "default": 0,
        },
        {
            "name": "gp_normalize",
            "kind": "bool",
            "doc": "fit the reward GP to normalised rewards (zero mean, "
            "unit variance; scikit-learn's ``normalize_y``), "
            "docs/design.md.",
            "default": True,
        },
        {
            "name": "explore_bonus",
            "kind": "float",
            "doc": "active only: the pick maximises EISP + explore_bonus "
            "x max EISP / sqrt(1 + n), n the database's samples in "
            "the candidate's CSM region (0 = off, the thesis).",
            "default": 0.0,
        },
        {
            "name": "max_region_streak",
            "kind": "int",
            "doc": "active only: when the newest max_region_streak x "
            "n_parallel samples of the database lie in one CSM "
            "region, the next pick avoids that region (0 = off, "
            "the thesis).",
            "default": 0,
        },
        {
            "name": "lr_refit",
            "kind": "bool",
            "doc": "active only: refit J(t)'s a and c at every block "
            "start after the first from the improvements observed "
            "so far (exponential models; False = fitted once on "
            "tau0, the thesis).",
            "default": False,
        },
        {
            "name": "n_parallel",
            "kind": "int",
            "doc": "task parameters practised side by side per block, "
            "greedy EISP picks (random: distinct draws), each with "
            "n_rollouts / n_parallel rollouts per update; the "
            "history's ``task`` records the first pick (1 = the "
            "thesis).",
            "default": 1,
        },
    ],
    "task_options": [
        {
            "name": "seed",
            "kind": "int",
            "doc": "base seed, in [0, 2**32); seed i's key is "
            "fold_in(PRNGKey(seed), i).",
            "default": 0,
        },
        {
            "name": "horizon",
            "kind": "float",
            "doc": "episode length, seconds (None: the task's own).",
            "default": None,
        },
        {
            "name": "batch_mode",
            "kind": "choices",
            "choices": ["auto", "vmap", "map"],
            "doc": "worlds per device: vmap (GPU, and with --backend c), "
            "map (CPU) or auto.",
            "default": "auto",
        },
        {
            "name": "backend",
            "kind": "choices",
            "choices": ["mjx", "c"],
            "doc": "physics: MJX (fast on a GPU) or MuJoCo C through a "
            "callback (fast on a CPU).",
            "default": "mjx",
        },
        {
            "name": "physics",
            "kind": "choices",
            "choices": ["default", "fast", "it1", "warp"],
            "doc": "solver settings of the scene (docs/scenes.md): a "
            "``scene.PHYSICS_PRESETS`` name or a dict of "
            "``PHYSICS_KEYS`` overrides (None: the scene files' "
            "own).",
            "default": None,
        },
        {
            "name": "impl",
            "kind": "choices",
            "choices": ["jax", "warp"],
            "doc": "MJX's implementation: jax (MJX-JAX) or warp (MuJoCo "
            "Warp, NVIDIA GPUs, pip install -e '.[warp]') (None: "
            "jax).",
            "default": None,
        },
        {
            "name": "toy_params",
            "kind": "int",
            "doc": "policy size of the toy task (None: its default).",
            "default": 4,
        },
        {
            "name": "preset",
            "kind": "str",
            "doc": "the learners' named preset (``LearnerConfig.preset``, "
            "docs/design.md; None: the defaults); the experiment's "
            "own settings (rollouts, Delta, ...) and variants go on "
            "top.",
            "default": None,
        },
    ],
    "study_spec": [
        {"name": "n_seeds", "kind": "int", "doc": "independent runs.", "default": 2},
        {
            "name": "chunk",
            "kind": "int",
            "doc": "policy updates per chunk (progress and checkpoint granularity).",
            "default": 5,
        },
    ],
    "learner_presets": ["thesis"],
    "physics_presets": ["default", "fast", "it1", "warp"],
    "impls": ["jax", "warp"],
    "task_names": ["ball_in_cup", "basketball", "basketball2d", "toy"],
    "experiments": {
        "csm-optima": {
            "section": "5.1.1",
            "first_task_only": True,
            "options": [
                {
                    "name": "seeds",
                    "kind": "int",
                    "doc": "independent runs",
                    "default": 16,
                },
                {
                    "name": "updates",
                    "kind": "int",
                    "doc": "policy updates (PoWER iterations) per run",
                    "default": 20,
                },
                {
                    "name": "rollouts",
                    "kind": "int",
                    "doc": "PoWER rollouts per update",
                    "default": 10,
                },
                {
                    "name": "n_best",
                    "kind": "int",
                    "doc": "PoWER importance sampler: best n rollouts",
                    "default": None,
                },
                {
                    "name": "fit_csm_hyper",
                    "kind": "bool",
                    "doc": "fit the CSM GP's hyper-parameters by evidence",
                    "default": False,
                },
            ],
        },
        "learning-rate": {
            "section": "5.2",
            "first_task_only": False,
            "options": [
                {
                    "name": "seeds",
                    "kind": "int",
                    "doc": "independent runs",
                    "default": 16,
                },
                {
                    "name": "updates",
                    "kind": "int",
                    "doc": "policy updates (PoWER iterations) per run",
                    "default": 20,
                },
                {
                    "name": "rollouts",
                    "kind": "int",
                    "doc": "PoWER rollouts per update",
                    "default": 10,
                },
                {
                    "name": "n_best",
                    "kind": "int",
                    "doc": "PoWER importance sampler: best n rollouts",
                    "default": None,
                },
                {
                    "name": "n_taus",
                    "kind": "int",
                    "doc": "task parameters spread over the range",
                    "default": 5,
                },
            ],
        },
        "random-optima": {
            "section": "5.1.2",
            "first_task_only": True,
            "options": [
                {
                    "name": "seeds",
                    "kind": "int",
                    "doc": "independent runs",
                    "default": 32,
                },
                {
                    "name": "init_updates",
                    "kind": "int",
                    "doc": "PoWER updates on tau0 first (None: 6 / 5 per task)",
                    "default": None,
                },
                {
                    "name": "to_optimum",
                    "kind": "int",
                    "doc": "PoWER updates per task ('to the optimum')",
                    "default": 6,
                },
                {
                    "name": "tasks_learned",
                    "kind": "int",
                    "doc": "tasks learned after the initial one",
                    "default": 8,
                },
                {
                    "name": "rollouts",
                    "kind": "int",
                    "doc": "PoWER rollouts per update",
                    "default": 10,
                },
                {
                    "name": "n_best",
                    "kind": "int",
                    "doc": "PoWER importance sampler: best n rollouts",
                    "default": None,
                },
                {
                    "name": "gp_steps",
                    "kind": "int",
                    "doc": "Adam steps per reward-GP fit",
                    "default": 300,
                },
                {
                    "name": "gp_restarts",
                    "kind": "int",
                    "doc": "restarts per reward-GP fit",
                    "default": 16,
                },
                {
                    "name": "chunk",
                    "kind": "int",
                    "doc": "updates per checkpoint (None: a divisor in 5..10)",
                    "default": None,
                },
            ],
        },
        "dasilva": {
            "section": "5.1.3",
            "first_task_only": True,
            "options": [
                {
                    "name": "seeds",
                    "kind": "int",
                    "doc": "independent runs",
                    "default": 32,
                },
                {
                    "name": "init_updates",
                    "kind": "int",
                    "doc": "PoWER updates on tau0 first (None: 6 / 5 per task)",
                    "default": None,
                },
                {
                    "name": "to_optimum",
                    "kind": "int",
                    "doc": "PoWER updates per task ('to the optimum')",
                    "default": 6,
                },
                {
                    "name": "tasks_learned",
                    "kind": "int",
                    "doc": "tasks learned after the initial one",
                    "default": 8,
                },
                {
                    "name": "rollouts",
                    "kind": "int",
                    "doc": "PoWER rollouts per update",
                    "default": 10,
                },
                {
                    "name": "n_best",
                    "kind": "int",
                    "doc": "PoWER importance sampler: best n rollouts",
                    "default": None,
                },
                {
                    "name": "gp_steps",
                    "kind": "int",
                    "doc": "Adam steps per reward-GP fit",
                    "default": 300,
                },
                {
                    "name": "gp_restarts",
                    "kind": "int",
                    "doc": "restarts per reward-GP fit",
                    "default": 16,
                },
                {
                    "name": "chunk",
                    "kind": "int",
                    "doc": "updates per checkpoint (None: a divisor in 5..10)",
                    "default": None,
                },
            ],
        },
        "active-vs-random": {
            "section": "5.4",
            "first_task_only": False,
            "options": [
                {
                    "name": "seeds",
                    "kind": "int",
                    "doc": "independent runs",
                    "default": 128,
                },
                {
                    "name": "updates",
                    "kind": "int",
                    "doc": "policy updates (PoWER iterations) per run",
                    "default": 40,
                },
                {
                    "name": "init_updates",
                    "kind": "int",
                    "doc": "PoWER updates on tau0 first (None: 6 / 5 per task)",
                    "default": None,
                },
                {
                    "name": "delta",
                    "kind": "int",
                    "doc": "PoWER updates per selected task (Delta)",
                    "default": 2,
                },
                {
                    "name": "rollouts",
                    "kind": "int",
                    "doc": "PoWER rollouts per update",
                    "default": 10,
                },
                {
                    "name": "n_best",
                    "kind": "int",
                    "doc": "PoWER importance sampler: best n rollouts",
                    "default": None,
                },
                {
                    "name": "gp_steps",
                    "kind": "int",
                    "doc": "Adam steps per reward-GP fit",
                    "default": 300,
                },
                {
                    "name": "gp_restarts",
                    "kind": "int",
                    "doc": "restarts per reward-GP fit",
                    "default": 16,
                },
                {
                    "name": "chunk",
                    "kind": "int",
                    "doc": "updates per checkpoint (None: a divisor in 5..10)",
                    "default": None,
                },
                {
                    "name": "report_seeds",
                    "kind": "int",
                    "nargs": "+",
                    "doc": "also report statistics of the first n seeds (thesis: 5)",
                    "default": (5,),
                },
            ],
        },
        "reward-model": {
            "section": "5.3",
            "first_task_only": True,
            "options": [
                {
                    "name": "seeds",
                    "kind": "int",
                    "doc": "independent runs",
                    "default": 128,
                },
                {
                    "name": "init_updates",
                    "kind": "int",
                    "doc": "PoWER updates on tau0 first (None: 6 / 5 per task)",
                    "default": None,
                },
                {
                    "name": "delta",
                    "kind": "int",
                    "doc": "PoWER updates per selected task (Delta)",
                    "default": 2,
                },
                {
                    "name": "blocks",
                    "kind": "int",
                    "doc": "task blocks of Algorithm 2 before the snapshot",
                    "default": 4,
                },
                {
                    "name": "rollouts",
                    "kind": "int",
                    "doc": "PoWER rollouts per update",
                    "default": 10,
                },
                {
                    "name": "n_best",
                    "kind": "int",
                    "doc": "PoWER importance sampler: best n rollouts",
                    "default": None,
                },
                {
                    "name": "gp_steps",
                    "kind": "int",
                    "doc": "Adam steps per reward-GP fit",
                    "default": 300,
                },
                {
                    "name": "gp_restarts",
                    "kind": "int",
                    "doc": "restarts per reward-GP fit",
                    "default": 16,
                },
            ],
        },
        "ablation": {
            "section": "5.4 / 6",
            "first_task_only": True,
            "options": [
                {
                    "name": "seeds",
                    "kind": "int",
                    "doc": "independent runs",
                    "default": 64,
                },
                {
                    "name": "updates",
                    "kind": "int",
                    "doc": "policy updates (PoWER iterations) per run",
                    "default": 40,
                },
                {
                    "name": "init_updates",
                    "kind": "int",
                    "doc": "PoWER updates on tau0 first (None: 6 / 5 per task)",
                    "default": None,
                },
                {
                    "name": "delta",
                    "kind": "int",
                    "doc": "PoWER updates per selected task (Delta)",
                    "default": 2,
                },
                {
                    "name": "rollouts",
                    "kind": "int",
                    "doc": "PoWER rollouts per update",
                    "default": 10,
                },
                {
                    "name": "n_best",
                    "kind": "int",
                    "doc": "PoWER importance sampler: best n rollouts",
                    "default": None,
                },
                {
                    "name": "gp_steps",
                    "kind": "int",
                    "doc": "Adam steps per reward-GP fit",
                    "default": 300,
                },
                {
                    "name": "gp_restarts",
                    "kind": "int",
                    "doc": "restarts per reward-GP fit",
                    "default": 16,
                },
                {
                    "name": "chunk",
                    "kind": "int",
                    "doc": "updates per checkpoint (None: a divisor in 5..10)",
                    "default": None,
                },
                {
                    "name": "variants",
                    "kind": "str",
                    "nargs": "+",
                    "doc": "subset of ['baseline', "
                    "'selection=all', "
                    "'eisp=candidate', 'delta=1', "
                    "'delta=4', 'c_d=-0.01', "
                    "'c_d=-1', 'lr=eq45', 'random', "
                    "'n_best=10', "
                    "'search=sep_cma_es', "
                    "'random+search=sep_cma_es', "
                    "'search=cma_es', "
                    "'random+search=cma_es', "
                    "'search=pgpe', "
                    "'random+search=pgpe']",
                    "default": (
                        "baseline",
                        "selection=all",
                        "eisp=candidate",
                        "delta=1",
                        "delta=4",
                        "c_d=-0.01",
                        "c_d=-1",
                        "lr=eq45",
                        "random",
                        "n_best=10",
                        "search=sep_cma_es",
                        "random+search=sep_cma_es",
                        "search=cma_es",
                        "random+search=cma_es",
                        "search=pgpe",
                        "random+search=pgpe",
                    ),
                },
            ],
        },
    },
    "scales": ["small", "budget", "full"],
    "time_model": [
        {
            "name": "step_ms",
            "kind": "float",
            "doc": "--dry-run time model of MJX: ms per physics step of a small batch.",
            "default": 0.8,
        },
        {
            "name": "world_us",
            "kind": "float",
            "doc": "--dry-run time model of MJX: extra us per step per world "
            "in a batch.",
            "default": 0.12,
        },
        {
            "name": "c_step_us",
            "kind": "float",
            "doc": "--dry-run time model of --backend c: us per physics step "
            "and world.",
            "default": 7.7,
        },
    ],
}
