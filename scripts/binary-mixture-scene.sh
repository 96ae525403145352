# Sourced by the mixture studies (mixture-study.sh, mixture-white-noise-study.sh):
#   binary_mixture_scene NAME MASS DIAMETER FRACTION RESTITUTION N DT D [DYNAMICS]
# prints the scene of a homogeneous binary mixture: species a (mass,
# diameter, fraction) among unit species b, RESTITUTION "a-a,a-b,b-b", N
# particles, time step DT, dimension D, 8 trajectories of seed 7 with
# 50 + 300 collisions per particle; DYNAMICS, extra [dynamics] lines.
binary_mixture_scene() {
  local name=$1 mass=$2 diameter=$3 fraction=$4 rest=$5 n=$6 dt=$7 dim=$8 dynamics=${9:-}
  local aa ab bb
  IFS=, read -r aa ab bb <<<"$rest"
  cat <<TOML
version = 1
name = "$name"
[system]
dimension = $dim
restitution = { "a-a" = $aa, "a-b" = $ab, "b-b" = $bb }
[[species]]
name = "a"
mass = $mass
diameter = $diameter
fraction = $fraction
[[species]]
name = "b"
fraction = $(python3 -c "print(1 - $fraction)")
[geometry]
kind = "homogeneous"
particles = $n
[dynamics]
${dynamics}time_step = $dt
[run]
trajectories = 8
seed = 7
equilibrate = { collisions_per_particle = 50 }
sample = { collisions_per_particle = 300 }
TOML
}
