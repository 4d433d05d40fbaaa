# The factor screen's rows (docs/results.md, "The factor screen"): each a string of --env-set /
# --set items. Sourced by run_screen.sh (the screen) and docs/results/lanes200k/run_sweep.sh (the
# sweep under a decided row), so that a row means the same in both.
declare -A ROW=(
  [F0]=""
  [F1]="--env-set action.target_lane=persistent"
  [F2]="--env-set action.path_length_offset=remaining"
  [F3]="--env-set action.brake_max=3.7 --env-set action.stanley_gain=0.5"
  [F4]="--env-set action.target_lane=persistent --env-set action.path_length_offset=remaining --env-set action.brake_max=3.7 --env-set action.stanley_gain=0.5"
)
ROW[F5]="${ROW[F4]} --env-set simulation_frequency=5 --env-set policy_frequency=0.5"
ROW[F6]="${ROW[F4]} --set gamma=0.95"
ROW[F7]="${ROW[F4]} --env-set reward.normalize=false"
ROW[F8]="${ROW[F5]} --set gamma=0.95"
ROW[F9]="${ROW[F4]} --set exploration=authors-gate --set schedule=linear --set epsilon_start=0.5 --set epsilon_end=0.01 --set noise_std_start=0.2 --set noise_std_end=0.001 --set decay_fraction=0.4"
ROW[F10]="${ROW[F9]} --set test_option=least-uncertain"
# extension rows beyond the paper (HPA-MoEC only; docs/agent.md, "Extensions beyond the paper")
ROW[E1]="${ROW[F4]} --set exploration_guard=mobil"
ROW[E2]="${ROW[F4]} --set warmup=rule-hybrid --set learning_starts=10000"
ROW[E3]="${ROW[E1]} --set warmup=rule-hybrid --set learning_starts=10000"
