# Tracking leaderboard, version 2 (dataset v1; issue 24): every tracker of version 1
# (configs/tracking/v1.yaml, leaderboards/tracking.md, both unchanged), the temporal filters with
# the learned prior (contirob_gym.tracking.filters) and the estimation floor of every variant
# (contirob_gym.tracking.floor), all under every sensing variant. Run (niced):
#   nice contirob track configs/tracking/v2.yaml --no-progress
# It took 12 min 58 s elapsed on 2 cores at load average 10 (25 % of a core on average: 191 s of
# user CPU, so about 3.5 min on an idle machine); of the 153 s of CPU inside tracker updates,
# identify(budget=1000) took 51 s, nearest-frame 34 s, warm LM 24 s, PPO 22 s, the two EKFs 9 s,
# the regressor 7 s and the smoother 6 s; the floors, loading and writing the rest.
# and check the page against its raw file (on any CPU):
#   contirob track configs/tracking/v2.yaml --check
#
# Tuning (train only, never val or test): for every robot and variant, a seeded 30-trial Optuna
# TPE search (seed 0) over q, rho, floor and the prior's strength minimising the mean RMS error
# on the first 6 train trajectories; the best values are then scored on all val trajectories
# (the comments: train and val mean RMS and share solved). Values are written to 6 digits.
#   python -m contirob_gym.tracking.filters --tracker ekf:iterations=1,prior=v1 --trials 30 \
#     --trajectories 6 --out runs/tune-ekf.json
#   python -m contirob_gym.tracking.filters --tracker fixed-lag:window=4,iterations=1,prior=v1 \
#     --trials 30 --trajectories 6 --out runs/tune-fixed-lag.json
# (each split over two processes with --robot: 41 min of process wall time, about 21 min
# elapsed, on 2 cores shared with other jobs).
# The smoother's window is 4 frames, the largest that stays within the CPU budget at K = 5.
version: 2
dataset: v1
split: test
robots:                     # robot: K
  one_segment: 3
  two_segment: 5
  one_segment_helical: 3
  two_segment_helical: 5
sensing: [clean, noisy, sparse, fewer]
trackers:
  - {name: straight}
  - {name: gauss-newton-warm, budget: 7}      # one LM iteration per frame (Jacobian + 1 trial)
  - {name: gauss-newton-warm, budget: 14}     # two
  - {name: gauss-newton-warm, budget: 35}     # five
  - {name: identify, budget: 1000}            # from scratch every frame
  - {name: nearest-frame, budget: 0}          # closest train frame's optimum, no evaluation
  - {name: nearest-frame, budget: 7}          # ... refined by one LM iteration
  # the regressor of the robot's static task (trained on its static train shapes), seed 0
  - name: regressor
    budget: 0
    models: {one_segment: configs/methods/regressor-loaded.seed0.pt,
              two_segment: configs/methods/regressor-loaded-s-shape.seed0.pt,
              one_segment_helical: configs/methods/regressor-helical.seed0.pt,
              two_segment_helical: configs/methods/regressor-helical-s-shape.seed0.pt}
  - name: regressor
    budget: 7
    models: {one_segment: configs/methods/regressor-loaded.seed0.pt,
              two_segment: configs/methods/regressor-loaded-s-shape.seed0.pt,
              one_segment_helical: configs/methods/regressor-helical.seed0.pt,
              two_segment_helical: configs/methods/regressor-helical-s-shape.seed0.pt}
  # PPO on ContinuumTrack-v0 (one evaluation per frame), 2M steps: seeds 0-2 on the one-segment
  # robot, seed 0 on the others:
  #   contirob train ppo-track --robot ROBOT --K K --timesteps 2000000 --seed S \
  #     --out configs/tracking/ppo-ROBOT.seedS.zip
  - name: ppo
    models: {one_segment: configs/tracking/ppo-one_segment.seed0.zip,
             two_segment: configs/tracking/ppo-two_segment.seed0.zip,
             one_segment_helical: configs/tracking/ppo-one_segment_helical.seed0.zip,
             two_segment_helical: configs/tracking/ppo-two_segment_helical.seed0.zip}
  - {name: ppo, models: {one_segment: configs/tracking/ppo-one_segment.seed1.zip}}
  - {name: ppo, models: {one_segment: configs/tracking/ppo-one_segment.seed2.zip}}
  # the EKF without the prior (configs/tracking/v1-filters.yaml: tuned on train, 25 trials)
  - name: ekf
    iterations: 1
    tuned:
      one_segment:
        clean: {q: 449.8, rho: 1.669, floor: 0.001486}  # train RMS 0.0166 mm
        noisy: {q: 9.893, rho: 0.2639, floor: 0.0001347}  # train RMS 0.623 mm
        sparse: {q: 0.5799, rho: 1.165, floor: 4.169e-05}  # train RMS 0.0183 mm
        fewer: {q: 0.3124, rho: 1.337, floor: 2.856e-05}  # train RMS 0.017 mm
      two_segment:
        clean: {q: 0.5974, rho: 1.238, floor: 2.867e-05}  # train RMS 0.76 mm
        noisy: {q: 224.8, rho: 0.6497, floor: 0.0002713}  # train RMS 2.43 mm
        sparse: {q: 4504, rho: 0.3382, floor: 0.003272}  # train RMS 2.06 mm
        fewer: {q: 3.891, rho: 0.3561, floor: 1.28e-05}  # train RMS 0.828 mm
      one_segment_helical:
        clean: {q: 0.7498, rho: 1.578, floor: 7.748e-05}  # train RMS 0.26 mm
        noisy: {q: 184.5, rho: 0.7045, floor: 0.0003099}  # train RMS 1.03 mm
        sparse: {q: 13, rho: 1.629, floor: 0.0003999}  # train RMS 0.267 mm
        fewer: {q: 17.03, rho: 1.341, floor: 0.0002403}  # train RMS 0.263 mm
      two_segment_helical:
        clean: {q: 1.741, rho: 1.109, floor: 3.468e-05}  # train RMS 0.637 mm
        noisy: {q: 274.1, rho: 0.6842, floor: 0.008315}  # train RMS 2.53 mm
        sparse: {q: 65.27, rho: 0.9942, floor: 0.0003348}  # train RMS 1.4 mm
        fewer: {q: 3.975, rho: 0.7851, floor: 3.686e-05}  # train RMS 0.704 mm
  - name: ekf
    iterations: 1
    prior: v1               # the Gaussian prior of the robot's train optima (priors.learn_prior)
    tuned: &ekf_tuned
      one_segment:
        clean: {q: 0.277491, rho: 1.8811, floor: 2.82403e-05, strength: 0.123843}  # train 0.0165 mm 100.0 %, val 0.019 mm 100.0 %
        noisy: {q: 26.5012, rho: 0.207462, floor: 0.000360695, strength: 0.0884742}  # train 0.561 mm 92.6 %, val 0.574 mm 92.2 %
        sparse: {q: 0.866772, rho: 1.04441, floor: 4.4416e-05, strength: 0.00817863}  # train 0.0184 mm 100.0 %, val 0.021 mm 100.0 %
        fewer: {q: 258.316, rho: 1.53125, floor: 0.000629207, strength: 0.000221945}  # train 0.017 mm 100.0 %, val 0.0195 mm 100.0 %
      two_segment:
        clean: {q: 222.614, rho: 1.01332, floor: 0.000308987, strength: 0.000512909}  # train 0.76 mm 100.0 %, val 0.806 mm 99.9 %
        noisy: {q: 937.711, rho: 0.688522, floor: 2.57177e-05, strength: 0.26208}  # train 2.1 mm 50.7 %, val 2.17 mm 47.2 %
        sparse: {q: 5585.22, rho: 1.899, floor: 0.00921015, strength: 0.0808934}  # train 0.913 mm 100.0 %, val 1.03 mm 98.1 %
        fewer: {q: 283.95, rho: 0.813544, floor: 0.000867833, strength: 1.20917}  # train 0.823 mm 100.0 %, val 0.879 mm 99.9 %
      one_segment_helical:
        clean: {q: 51.3186, rho: 1.38365, floor: 0.000738131, strength: 0.135838}  # train 0.26 mm 100.0 %, val 0.219 mm 100.0 %
        noisy: {q: 1004.31, rho: 0.404836, floor: 2.86421e-05, strength: 0.959467}  # train 0.923 mm 63.5 %, val 0.935 mm 61.3 %
        sparse: {q: 5.23568, rho: 1.19458, floor: 9.0413e-05, strength: 2.10675}  # train 0.267 mm 100.0 %, val 0.225 mm 100.0 %
        fewer: {q: 11.2539, rho: 1.71505, floor: 0.000262369, strength: 0.0011168}  # train 0.263 mm 100.0 %, val 0.222 mm 100.0 %
      two_segment_helical:
        clean: {q: 13.3209, rho: 1.09239, floor: 0.000121983, strength: 0.00276949}  # train 0.637 mm 99.9 %, val 0.659 mm 100.0 %
        noisy: {q: 292.056, rho: 0.65015, floor: 3.56649e-05, strength: 0.238048}  # train 2.19 mm 46.5 %, val 2.16 mm 46.3 %
        sparse: {q: 9006.27, rho: 0.782654, floor: 0.00349557, strength: 0.745927}  # train 0.843 mm 99.5 %, val 0.826 mm 100.0 %
        fewer: {q: 117.026, rho: 1.71229, floor: 0.000999291, strength: 1.1845}  # train 0.681 mm 99.9 %, val 0.701 mm 100.0 %
  - name: fixed-lag
    window: 4
    iterations: 1
    prior: v1
    tuned:
      one_segment:
        clean: {q: 38.1735, rho: 0.238104, floor: 9.50285e-05, strength: 1.07572}  # train 0.0167 mm 100.0 %, val 0.0191 mm 100.0 %
        noisy: {q: 28.5129, rho: 0.495607, floor: 0.0018351, strength: 0.238148}  # train 0.6 mm 90.8 %, val 0.608 mm 89.6 %
        sparse: {q: 2390.22, rho: 0.521473, floor: 0.00314428, strength: 0.0009583}  # train 0.018 mm 100.0 %, val 0.0209 mm 100.0 %
        fewer: {q: 154.636, rho: 0.67742, floor: 0.000924849, strength: 0.00313612}  # train 0.017 mm 100.0 %, val 0.0196 mm 100.0 %
      two_segment:
        clean: {q: 5.7549, rho: 1.07943, floor: 0.000155488, strength: 0.0562323}  # train 0.76 mm 100.0 %, val 0.806 mm 99.9 %
        noisy: {q: 414.425, rho: 0.739733, floor: 0.000474404, strength: 0.575564}  # train 2.03 mm 56.0 %, val 2.16 mm 48.9 %
        sparse: {q: 3092, rho: 0.77344, floor: 0.00208024, strength: 1.19102}  # train 0.913 mm 100.0 %, val 1.02 mm 98.3 %
        fewer: {q: 1318.13, rho: 1.38823, floor: 0.000959216, strength: 0.768561}  # train 0.824 mm 100.0 %, val 0.878 mm 99.9 %
      one_segment_helical:
        clean: {q: 14.984, rho: 1.95354, floor: 0.000395044, strength: 0.0154644}  # train 0.26 mm 100.0 %, val 0.219 mm 100.0 %
        noisy: {q: 527.972, rho: 0.489922, floor: 0.00193405, strength: 0.374193}  # train 0.925 mm 64.0 %, val 0.918 mm 63.8 %
        sparse: {q: 20.5936, rho: 1.34534, floor: 0.000598821, strength: 0.00115923}  # train 0.266 mm 100.0 %, val 0.225 mm 100.0 %
        fewer: {q: 39.7253, rho: 1.31093, floor: 0.000593478, strength: 0.00249957}  # train 0.263 mm 100.0 %, val 0.222 mm 100.0 %
      two_segment_helical:
        clean: {q: 0.115059, rho: 0.972263, floor: 1.33053e-05, strength: 0.838687}  # train 0.637 mm 99.9 %, val 0.66 mm 100.0 %
        noisy: {q: 186.318, rho: 0.902351, floor: 0.00205415, strength: 0.430966}  # train 2.15 mm 48.0 %, val 2.13 mm 47.3 %
        sparse: {q: 2679.71, rho: 1.77536, floor: 0.00366046, strength: 0.431085}  # train 0.841 mm 99.8 %, val 0.831 mm 100.0 %
        fewer: {q: 13.9136, rho: 1.59679, floor: 0.000362401, strength: 8.26351}  # train 0.682 mm 99.9 %, val 0.702 mm 100.0 %
  # estimation floors (not trackers): per-frame CRB of the stated noise, per-frame Bayesian CRB
  # with the learned prior, posterior CRB of the trajectory under the EKF's tuned model
  - {name: floor, bound: crb}
  - {name: floor, bound: bcrb}
  - {name: floor, bound: pcrb, tuned: *ekf_tuned}
raw: leaderboards/raw/tracking-v2.csv.gz
page: leaderboards/tracking-v2.md
