"""``hpamoec report``: the paper's tables and figures, regenerated from a sweep folder.

Reads the sweep layout of :mod:`hpamoec.experiments.runs` (``<method>/seed<S>/eval/<scenario>.csv``
for the tables and box plots, ``episodes.csv`` for the training curves, ``progress.csv`` for the
epistemic uncertainty) and writes to ``REPORT_DIR`` (default ``RUNS_DIR/report``):

- ``report.md``: every table and figure on one page;
- ``settings.json``: the sweep settings reported on (the folders' sweep.json, merged) and the
  folders (``sweeps``); ``hpamoec compare`` reads it to check that columns may be paired;
- ``table_<scenario>_<group>.md`` / ``.tex``: the paper's table layout (group ``comparison``:
  DQN, SAC-C, PPO-H, SAC-H, HPA-MoEC; ``ablation``: HPA-MoEC, HPA-Mo, HPA, DA-Mo, w/o EU-E; both
  end with the rule-based driver), cells ``mean ± std`` over seeds, and the paper's published
  numbers in a row labelled "paper" under each method the paper reports for that scenario;
- ``summary.csv`` (scenario, method, metric, mean, std, seeds) and ``per_seed.csv`` (each seed's
  value of each metric): the numbers behind the tables at full precision;
- ``fig_train_<group>.png``: (a) total reward per training episode and (b) collision rate of
  training episodes vs transitions, smoothed, mean over seeds with a ±1 std band;
- ``fig_test_<scenario>_<group>.png``: box plots of AR, AS, VS, VA over all test episodes;
- ``fig_eu.png``: epistemic uncertainty during training, (a) average and (b-d) per lane decision
  (LLC, LK, RLC), HPA-MoEC vs w/o EU-E.
- with ``--eval-at`` milestones: ``budget.csv`` / ``table_budget.md`` (test metrics against the
  training budget) and ``trend.csv`` / ``trend.md`` ("does training help?": each method's final
  budget minus its first milestone, paired by seed, :func:`trend_rows`).
- ``references.csv`` / ``references.md``: each learning method against the reference drivers
  (``rule``, ``rule-hybrid``), seed by seed with a Student-t CI, and whether it beats them on AR
  and CR (:func:`reference_rows`);
- ``health.csv`` / ``health.md``: each learning run's training-health signals over its last 10 % of
  training (:func:`health_rows`), where its progress.csv logged them.

How a table cell is computed: for every seed, the metric over that seed's test episodes (the
mean; for CR per step the pooled rate ``100 * unsafe episodes / decision steps``, as
:func:`hpamoec.envs.metrics.aggregate`); then the mean and the sample standard deviation
(``ddof = 1``) of those per-seed values. Methods missing from the sweep are left out.

The package, one module per job (each imports only the public names of the others):

- ``inputs``: finding a sweep's runs and reading their files, each checked (ranges, order, counts);
- ``tables``: the table groups, columns, labels and scenarios, the per-seed numbers, and the
  Markdown and LaTeX tables;
- ``analyses``: intervals and the paper's claims, the reference drivers, the budget table, the
  checkpoint window, the trend;
- ``health``: the training-health signals and their table;
- ``figures``: the figures;
- ``command``: :func:`make_report`, which writes the folder step by step, and the command line.
"""

from hpamoec.experiments.report.analyses import (budget_markdown, budget_table, claims_for, claims_markdown,
                                                 beats_reference, interval_markdown, interval_table,
                                                 late_window_per_seed, reference_markdown, reference_rows,
                                                 trend_markdown, trend_rows)
from hpamoec.experiments.report.command import SETTINGS_FILE, add_arguments, make_report, report_file_names, run
from hpamoec.experiments.report.figures import (figure_budget, figure_eu, figure_exploration, figure_test_boxes,
                                                figure_training)
from hpamoec.experiments.report.health import HEALTH_SIGNALS, health_markdown, health_rows
from hpamoec.experiments.report.inputs import (EPISODE_RANGES, EVAL_RANGES, LANE_EVENT_KEYS, PROGRESS_RANGES,
                                               check_training_logs, discover_runs, discover_sweeps, legacy_nl,
                                               load_budget_episodes, load_test_episodes, read_episodes,
                                               read_eval_csv, read_progress, read_table, training_returns,
                                               unfinished_runs)
from hpamoec.experiments.report.tables import (CI_METRICS, GROUPS, REPORT_SCENARIOS, SCENARIO_TITLES, TABLE_COLUMNS,
                                               TABLE_METRICS, fmt_metric, per_seed_metrics, plain_label,
                                               summarize_seeds)

__all__ = [
    "CI_METRICS", "EPISODE_RANGES", "EVAL_RANGES", "GROUPS", "HEALTH_SIGNALS", "LANE_EVENT_KEYS", "PROGRESS_RANGES",
    "REPORT_SCENARIOS", "SCENARIO_TITLES", "SETTINGS_FILE", "TABLE_COLUMNS", "TABLE_METRICS", "add_arguments",
    "beats_reference", "budget_markdown", "budget_table", "check_training_logs", "claims_for", "claims_markdown",
    "discover_runs", "discover_sweeps", "figure_budget", "figure_eu", "figure_exploration", "figure_test_boxes",
    "figure_training",
    "fmt_metric", "health_markdown", "health_rows", "interval_markdown", "interval_table", "late_window_per_seed",
    "legacy_nl", "load_budget_episodes", "load_test_episodes", "make_report", "per_seed_metrics", "plain_label",
    "read_episodes", "read_eval_csv", "read_progress", "read_table", "reference_markdown", "reference_rows",
    "report_file_names", "run", "summarize_seeds", "training_returns", "trend_markdown", "trend_rows", "unfinished_runs",
]
