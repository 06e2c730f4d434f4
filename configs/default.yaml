# elastic-mocap default configuration: every key, with its default and what it does.
# Sections run in order: parse -> unroll -> landmarks -> match -> blend -> export.
# Unknown or misspelt keys are errors (file, line and key are named).

parse:
  strict_frames: false        # true: 'Frames:' disagreeing with the MOTION rows is an error, not a warning

unroll:
  rotation: euler             # euler (Euler-filtered radians, as in the paper) | expmap (log of R_mean^T R, per joint)
  channels: body              # body (no fingers, thumbs, hand/toe end joints) | all | lower_body (legs and pelvis)
  weights: {}                 # joint name -> weight of its channels in the curve, e.g. {LeftLeg: 2.0}
  tpose: auto                 # auto (drop a leading T-pose frame, with a warning) | keep | drop
  smooth_hz: null             # zero-phase low-pass cut-off (Hz) of the matching curve only; null = off
  locomotion_joint: null      # joint carrying the travel; null = first joint with moving horizontal position
  moving_tolerance_deg: 1.0e-6  # a channel moving less than this in both clips is not part of the curve

landmarks:
  source: knees               # knees (knee-crossing detection) | manual (manual_file) | none
  manual_file: null           # YAML/JSON with per-clip landmark frames or seconds (source: manual)
  select: matched             # matched (the events of A and B paired by a monotone alignment: knee crossings of
                              # both sides, clearances, turns; every pair a landmark) | first:K (the paper:
                              # K = 3 gated knee crossings) | all (counts must agree) | common-prefix
  up_axis: Y                  # X | Y | Z
  heading: facing             # facing (up x hip vector) | travel (direction of the locomotion joint)
  left_knee: null             # knee joint names; null = found by name patterns (LeftKnee, LeftLeg, LowerLeg_L ...)
  right_knee: null
  min_speed_leg_per_s: 0.1    # events count only while the locomotion joint moves faster (leg lengths per s)
  hysteresis_leg: 0.02        # |knee distance| must exceed this (leg lengths) on both sides of an event; the events
                              # raise it to 0.1 of the clip's knee amplitude where that is larger (issue #24)

match:
  grid: common                # common (both curves resampled to N uniform nodes) | native (only if rates are close)
  max_nodes: 2000             # cap on N for the common grid
  resample: cubic             # cubic (C2 spline through the frames: no kinks at the frames for the warp to line
                              # up) | linear (piecewise-linear)
  landmark_weight: null       # scale-free landmark weight; null = the elastic core's default
  exact_landmarks: false      # true: landmarks are hard constraints (DP per landmark interval)
  symmetric: false            # true: the symmetric energy (inverse landmark term as well)
  knee_signal_weight: 0.0     # > 0: both matched curves get one more channel, this weight times the knee signal
                              # <p_lknee - p_rknee, forward> / leg length, whose zeros are the knee crossings:
                              # the data term then lines up what defines the landmarks (bench/quality.py: 30)
  ends: free                  # free (retime: B's extra steps before the first and after the last matched event
                              # are cut, and a B shorter than A covers only its part of A; blend: the blend
                              # covers the matched span, a warning says what was left out) | fixed (whole clips)
  no_steps: refuse            # a clip without knee crossings or clearances (a standing take): refuse (batch:
                              # skipped; mean: left out) | uniform (retime: B stretched evenly over A, also
                              # `retime --uniform`; blend: the elastic method's identity warp)
  max_speed_ratio: 2.5        # the sidecar records the warp's slope range; warn when B plays faster than this
                              # (or slower than 1 / this) for longer than 0.25 s while B moves; the smooth
                              # warp keeps inside [1 / this, this] unless the landmarks force it out (a warning)
  smoothing: rate             # rate (a warp whose speed ratio changes at most max_speed_rate per second, through
                              # the landmarks: no stutter) | off (the exact optimum of the landmark energy, the
                              # paper's; its speed may jump from frame to frame)
  max_speed_rate: 3.0         # per second of A: 3 takes B from 1x to 2x in no less than a third of a second
  turn_weight: 0.0            # > 0: the heading rate (radians per second times this) joins the matched curves
  space: angles               # angles (the joint-angle curve) | positions (joint positions in the walker's own
                              # frame: root-relative, heading removed, in leg lengths; registration curves)
  dp:
    stencil: 6                # M: moves (a, b) coprime, 1 <= a, b <= M (6: 23 moves, 7: 35, 10: 63)
    band: auto                # auto (banded coarse-to-fine above 4e6 cells) | full | an integer band half-width
  refine:
    enabled: true             # gradient refinement of the DP warp on the sqrt(phi') sphere
    max_iter: 300               # refinement steps per stage
    min_slope: 1.0e-3           # phi' never drops below this during refinement
    memory: 30                # L-BFGS memory
    rtol: 2.0e-4              # windowed stop: stop when the last `window` steps together lowered the energy by at
    window: 30                # most rtol max(|E|, 1e-3 scale); window 0: off (only max_iter, gradient, energy stops)
    judge: smoothed           # energy that picks the DP or the refined warp: smoothed (the refinement's C1 model
                              # of q_b; ranks warps of sampled smooth motion by accuracy) | exact (the discrete
                              # energy of the piecewise-constant SRVs); reported energies are exact either way

blend:
  method: elastic-landmarks   # linear | elastic | elastic-reparam | elastic-landmarks
  tau: 0.5                    # 0 = first clip (A), 1 = second clip (B)
  timing: interpolated        # interpolated (through gamma_tau) | reference (keep A's timing)
  anchoring: true             # anchor the geodesic at matched landmarks so drift cannot accumulate
  contacts: preserve          # preserve (planted feet stay planted, on the ground: leg IK after blending) | off;
                              # linear always stays raw (the baseline)

export:
  precision: 6                # decimals written to BVH
  usd: false                  # also write OUT.usda next to each BVH
  meters_per_unit: null       # null = guessed from the skeleton height

events:                       # the events beyond the knee crossings (landmarks.select: matched; pipeline.landmarks.events)
  clearance_ratio: 3.0        # a clearance (obstacle step, jump): the foot's peak above this many times the
                              # clip's median swing clearance
  clearance_min_leg: 0.2      # ... and at least this high (leg lengths: the guard)
  clearance_fallback_leg: 0.35  # a clip without swings: a clearance is a peak this high (leg lengths)
  clearance_straightness: 0.5 # the lifted leg at least this straight (hip-to-foot over the leg's length)
  clearance_peak_fraction: 0.95  # a clearance is timed at the centre of its run above this fraction of its peak
                              # (a flat top's argmax wanders)
  flight_min_s: 0.1           # both feet airborne at least this long: a jump
  knee_hysteresis: 0.1        # knee crossings: hysteresis as a fraction of the clip's knee amplitude (at least
                              # landmarks.hysteresis_leg)
  turn_gate_deg_s: 100.0      # knee crossings: none while the facing heading turns faster (degrees per second)
  turn_deg_per_s: 45.0        # a turn: the facing heading's rate above this (degrees per second)
  turn_min_s: 0.2             # ... for at least this long (seconds)
  gate_min_s: 0.3             # starts and stops: the standing and moving states around them last this long
  facing_smooth_s: 0.15       # smoothing of the heading for turns (seconds; a turn on the spot keeps its rate)

contacts:                     # foot contacts (pipeline.contacts.detect; lengths in leg lengths, speeds in leg
                              # lengths per second): contacts preserved by retime/blend, the viewer's strips,
                              # and the events' (a knee crossing needs the foot in swing; the clearances' swings)
  height_on_leg: 0.05         # a foot joint is planted below this height above its floor ...
  height_off_leg: 0.12        # ... and lifts above this one (hysteresis)
  speed_on_leg_s: 0.1         # clips without a swing: planted below this horizontal speed ...
  speed_off_leg_s: 0.1        # ... lifted above this one
  edge_speed_leg_s: 0.025     # an interval's edge frames: dropped where the foot moves faster than this (or twice
                              # the interval's own median speed), taken in while it stays where the interval has it
  min_duration_s: 0.05        # shorter contacts are dropped (seconds)
  speed_window_s: 0.016666666666666666  # speed measured over this window (seconds; one frame at 60 fps)
  ground_percentile: 5.0      # the clip's ground: this percentile of the foot joints' heights
  relative: true              # speed bounds relative to the clip's own swing speed (false: the absolute ones)
  speed_on_swing: 0.08        # relative: planted below this fraction of the median swing speed ...
  speed_off_swing: 0.12       # ... lifted above this one
  speed_min_leg_s: 0.1        # guards of the relative speed bounds: at least this ...
  speed_max_leg_s: 0.6        # ... and at most this
  airborne_leg: 0.05          # a foot "clearly airborne" (for the swing speed): this far above its floor
  floor_percentile: 10.0      # each joint role's floor: this percentile of its heights in a first pass's contacts
  landing_edge: 1.0           # a landing's first frames faster than the edge bound but not than this many times
                              # the "on" speed stay planted unless the foot still comes down

correspondence:               # the costs of pairing A's and B's events (landmarks.select: matched;
                              # pipeline.landmarks.correspondence)
  time_scale_s: 0.15          # knee crossings: a pair this far (seconds) from its predicted time costs 1
  unmatched_cost: 1.0         # price of leaving one knee crossing unmatched
  feature_weight: 0.5         # weight of the squared log-ratios of the events' features
  kinds: [knee, clearance, lift, jump, turn, start, stop]   # the event kinds that take part
  landmark_kinds: [knee, clearance, lift, jump, turn]       # the kinds whose pairs become landmarks of eq. 3.1
  tie_cost: 0.05              # base clocks within this of the cheapest are near-ties
  salient_unmatched_cost: 10.0  # price of leaving one salient event (clearance, turn, start, stop) unmatched
  salient_time_scale_periods: 1.0  # salient pairs: time scale in A's gait periods ...
  salient_time_scale_min_s: 0.5    # ... at least this (seconds)
  flight_mismatch_cost: 0.5   # a jump (both feet airborne) paired with a step over
  side_mismatch_cost: 0.25    # a clearance of the left foot paired with one of the right
  segment_window: 0.1         # knee window inside a segment between anchors, fraction of its duration in B
  max_window_periods: 0.45    # cap of that window, in B's gait periods
  end_events: 3               # free ends: offset clocks pair one of the first this many events of a kind
  max_clocks: 6               # free ends: offset clocks solved in full
  salient_turn_deg: 40.0      # turns of at least this many degrees are salient (anchors)
  side_swap_cost: 0.3         # next to an anchor, knee crossings may pair with the other side's at this price

loop:                         # `elastic-mocap loop` (a seamless walk cycle)
  cycles: 1                   # consecutive gait cycles in the loop
  root: travel                # travel (the same travel and turn every cycle) | in-place (a treadmill)
  origin: true                # in-place: the root starts at the ground plane's origin (false: where the cycle
                              # starts in the clip)
  margin_s: 0.2               # the cycle keeps this far (seconds) from starts, stops, turns and clearances
  contacts: preserve          # preserve (planted feet pinned through the seam by leg IK) | off

mean:                         # the elastic Karcher mean of a folder (`elastic-mocap mean`, job.kind: mean)
  max_iter: 10                # most Karcher steps
  tol: 5.0e-3                 # stop when a step moves the mean less (relative L2 change of its curve)
  reference: null             # starting clip (path, or name in the folder); null = the clip of median duration
  workers: null               # process-pool size for the alignments; null = the number of cores
  common_steps: false         # true: cut every clip to its first K knee crossings (K the smallest count, 0.25 s
                              # margins) so that clips of other step counts average step with step
  contacts: off               # off: the mean as averaged | preserve: the clips' planted feet pinned on it by leg
                              # IK (real takes: 6 -> 0.1 cm/s sliding; it also pins the heel rise of late stance)

job:                          # used by `elastic-mocap run CONFIG`
  kind: retime                # retime | blend | compare | loop | mean (loop needs only clip and output)
  reference: null             # clip A (the reference)
  clip: null                  # clip B (kind mean: the folder of clips)
  output: null                # output BVH (or folder, for compare)
