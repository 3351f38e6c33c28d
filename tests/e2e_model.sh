#!/bin/sh
# e2e_model.sh - `mountlab model` end to end: its JSON and CSV numbers against
# values known independently (physics.md's checks, closed forms), and every
# kind of refusal's exit status and message.
M=${MOUNTLAB_BIN:-./mountlab}
n=0; bad=0
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
ok() { n=$((n + 1)); echo "ok $n - $1"; }
nok() { n=$((n + 1)); bad=1; echo "not ok $n - $1"; [ -n "$2" ] && printf '%s\n' "$2" | sed 's/^/#   /'; }

# near A B TOL: |A - B| <= TOL
near() { awk -v a="$1" -v b="$2" -v t="$3" 'BEGIN { d = a - b; if (d < 0) d = -d; exit !(d <= t) }'; }
# field NAME ROW(1-based) from CSV on stdin
csvf() { awk -F, -v col="$1" -v row="$2" 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == col) c = i; next }
                                           NR == row + 1 { print $c }'; }

# --- numbers --------------------------------------------------------------
out=$("$M" model passive --freq 0.0001,10000 --csv)
lo=$(printf '%s\n' "$out" | csvf re 1); hi=$(printf '%s\n' "$out" | csvf re 2)
if near "$lo" 180.6486 0.001 && near "$hi" 235.74 0.05; then ok "passive asymptotes 180.65 and 235.7 N/mm (physics.md)"
else nok "passive asymptotes" "$out"; fi

hdr=$(printf '%s\n' "$out" | head -1)
[ "$hdr" = "freq_hz,re,im,mag,phase_deg" ] && ok "CSV header line" || nok "CSV header line" "$hdr"

# the |K| peak of eq. 2.13: about 269 N/mm near 23 Hz
out=$("$M" model passive --freq-range 15:35:401:lin --csv)
peak=$(printf '%s\n' "$out" | awk -F, 'NR > 1 && $4 > m { m = $4; f = $1 } END { print m, f }')
set -- $peak
if near "$1" 269 1.5 && near "$2" 23 1; then ok "passive |K| peaks at $1 N/mm near $2 Hz"
else nok "passive peak" "$peak"; fi

# bare plunger: acceleration/current is -90 degrees at sqrt(k_s/m_s)/(2 pi) = 27.335 Hz
out=$("$M" model plunger --freq 27.33527 --json)
ph=$(printf '%s\n' "$out" | sed 's/.*"phase_deg": \([-0-9.e+]*\).*/\1/')
near "$ph" -90 0.01 && ok "plunger -90 degrees at its natural frequency" || nok "plunger phase" "$out"

# JSON shape: an array of objects with the five fields, one per frequency
out=$("$M" model stiffness --freq 10,20,30 --json)
cnt=$(printf '%s\n' "$out" | grep -o '"freq_hz": [0-9.e+-]*, "re": [0-9.e+-]*, "im": [0-9.e+-]*, "mag": [0-9.e+-]*, "phase_deg": [0-9.e+-]*' | wc -l)
case "$out" in "["*"]") br=1;; *) br=0;; esac
[ "$cnt" -eq 3 ] && [ "$br" -eq 1 ] && ok "JSON array of 3 objects with freq_hz, re, im, mag, phase_deg" || nok "JSON shape" "$out"

# sensor_delay: phase shifted by -360 f tau_d exactly (100 Hz, 1 ms: -36 degrees)
a=$("$M" model stiffness --freq 100 --csv | csvf phase_deg 1)
b=$("$M" model stiffness --freq 100 --csv --effect sensor_delay:tau_d=0.001 | csvf phase_deg 1)
d=$(awk -v a="$a" -v b="$b" 'BEGIN { print b - a }')
near "$d" -36 1e-9 && ok "sensor_delay shifts the phase by -36 degrees at 100 Hz" || nok "sensor_delay" "$a $b"

# fixture_compliance: K k_f/(K + k_f) in magnitude when K is real: check at low frequency
k=$("$M" model stiffness --freq 0.001 --csv | csvf mag 1)
kf=$("$M" model stiffness --freq 0.001 --csv --effect fixture_compliance:k_f=500 | csvf mag 1)
want=$(awk -v k="$k" 'BEGIN { printf "%.15g", k * 500 / (k + 500) }')
near "$kf" "$want" 1e-6 && ok "fixture_compliance gives K k_f/(K + k_f)" || nok "fixture_compliance" "$k $kf $want"

# square_law: actuator gain proportional to the bias
a=$("$M" model actuator --freq 40 --bias 0.5 --effect square_law:kappa=3.2 --csv | csvf mag 1)
b=$("$M" model actuator --freq 40 --bias 1.5 --effect square_law:kappa=3.2 --csv | csvf mag 1)
r=$(awk -v a="$a" -v b="$b" 'BEGIN { print b / a }')
near "$r" 3 1e-9 && ok "square_law: actuator gain x3 from 0.5 A to 1.5 A bias" || nok "square_law" "$a $b"

# core_saturation: small amplitude leaves the gain, large lowers it
a=$("$M" model actuator --freq 40 --csv | csvf mag 1)
b=$("$M" model actuator --freq 40 --amp 0.001 --effect core_saturation:i_sat=0.5 --csv | csvf mag 1)
c=$("$M" model actuator --freq 40 --amp 1 --effect core_saturation:i_sat=0.5 --csv | csvf mag 1)
near "$a" "$b" 1e-4 && awk -v a="$a" -v c="$c" 'BEGIN { exit !(c < 0.8 * a) }' &&
    ok "core_saturation: describing function 1 at small amplitude, below 0.8 at 2 i_sat" || nok "core_saturation" "$a $b $c"

# tuning with H = 0 equals the stiffness test; eq. 4.35 as printed stiffens (docs/model.md)
a=$("$M" model stiffness --freq 47 --csv | csvf re 1)
b=$("$M" model tuning --freq 47 --controller "0" --csv | csvf re 1)
c=$("$M" model tuning --freq 47 --controller "(s+90)^2/(s*(s+240))" --csv | csvf re 1)
d=$("$M" model tuning --freq 47 --controller "-(s+90)^2/(s*(s+240))" --csv | csvf re 1)
near "$a" "$b" 1e-9 && ok "tuning with H = 0 is the stiffness" || nok "tuning H=0" "$a $b"
awk -v a="$a" -v c="$c" -v d="$d" 'BEGIN { exit !(c > a + 5 && d < a - 5) }' &&
    ok "eq. 4.35 as printed stiffens at 47 Hz, its negative softens" || nok "eq. 4.35 sign" "$a $c $d"

# --fs: the discrete controller with a zero-order hold; a constant H droops by sinc and lags half a sample
a=$("$M" model tuning --freq 100 --controller "0.5" --csv | csvf re 1)
b=$("$M" model tuning --freq 100 --controller "0.5" --fs 1000 --csv | csvf re 1)
awk -v a="$a" -v b="$b" 'BEGIN { exit !(a != b) }' && ok "--fs predicts with the sampled controller" || nok "--fs" "$a $b"

# --fs against the virtual rig's time simulation (sim.h, measured by hand: 163.1595+79.9484j at 40 Hz,
# controller at 2 kHz pre-warped at 40 Hz); the continuous H would give 163.003+78.862j
out=$("$M" model tuning --freq 40 --controller "-(s+90)^2/(s*(s+240))" --fs 2000:40 --csv)
re=$(printf '%s\n' "$out" | csvf re 1); im=$(printf '%s\n' "$out" | csvf im 1)
near "$re" 163.1595 0.01 && near "$im" 79.9484 0.01 && ok "--fs matches the time simulation of the discrete controller" || nok "--fs vs sim" "$out"

# --params: a file overrides the table (K_r only moves the real part)
printf '# softer rubber\nK_r = 170\n' > "$tmp/p.txt"
a=$("$M" model passive --freq 0.0001 --csv | csvf re 1)
b=$("$M" model passive --freq 0.0001 --csv --params "$tmp/p.txt" | csvf re 1)
d=$(awk -v a="$a" -v b="$b" 'BEGIN { print a - b }')
near "$d" 10 1e-6 && ok "--params K_r = 170 lowers the static stiffness by 10 N/mm" || nok "--params" "$a $b"

# --freq-range lin and log spacing
cnt=$("$M" model stiffness --freq-range 10:100:5:log --csv | awk -F, 'NR > 1 { print $1 }' | tr '\n' ' ')
[ "$cnt" = "10 17.7827941003892 31.6227766016838 56.2341325190349 100 " ] && ok "--freq-range log spacing" || nok "--freq-range log" "$cnt"
cnt=$("$M" model stiffness --freq-range 10:20:3:lin --csv | awk -F, 'NR > 1 { print $1 }' | tr '\n' ' ')
[ "$cnt" = "10 15 20 " ] && ok "--freq-range lin spacing" || nok "--freq-range lin" "$cnt"

# default output: a readable table with a header naming the test and unit
out=$("$M" model actuator --freq 40)
printf '%s\n' "$out" | head -1 | grep -q '^# actuator, N/A, bias 1 A' && ok "table header names test and unit" || nok "table" "$out"

# --design: the designed controller makes the tuning stiffness 0.6 x the passive over the band
for f in 36 48 59; do
    a=$("$M" model tuning --design 0.6:35:60 --amp 0.05 --freq $f --csv 2>"$tmp/design.err" | csvf mag 1)
    b=$("$M" model passive --freq $f --csv | csvf mag 1)
    r=$(awk -v a="$a" -v b="$b" 'BEGIN { print a / b }')
    near "$r" 0.6 0.03 && grep -q "designed H(s) = " "$tmp/design.err" &&
        ok "--design 0.6:35:60 gives |K| = $r x passive at $f Hz" || nok "--design at $f Hz" "$r $(cat "$tmp/design.err")"
done
"$M" model tuning --design 0.6:35:60:2 --amp 0.5 --freq 40 >/dev/null 2>"$tmp/design.err"
grep -q "warning: the current law needs .* not below the 1 A bias" "$tmp/design.err" &&
    ok "--design warns when the rig's interlocks would refuse the law" || nok "--design warning" "$(cat "$tmp/design.err")"

# effects without a closed form, through core/predict.h: nominal while the nonlinearity is idle,
# different once it acts
a=$("$M" model actuator --freq 30 --csv | csvf re 1)
b=$("$M" model actuator --freq 30 --amp 0.1 --effect bottom_out:x_gap=0.05 --csv | csvf re 1)
c=$("$M" model actuator --freq 30 --amp 2 --effect bottom_out:x_gap=0.05 --csv | csvf re 1)
near "$a" "$b" 1e-6 && awk -v a="$a" -v c="$c" 'BEGIN { exit !(c < 0.95 * a) }' &&
    ok "bottom_out: nominal while the plunger clears the stop, lower force per ampere at 2 A" || nok "bottom_out" "$a $b $c"
a=$("$M" model stiffness --freq 10 --csv | csvf im 1)
b=$("$M" model stiffness --freq 10 --amp 0.0005 --effect turbulent_track:R_q=1e-12 --csv | csvf im 1)
c=$("$M" model stiffness --freq 10 --amp 2 --effect turbulent_track:R_q=1e-12 --csv | csvf im 1)
near "$a" "$b" 0.01 && awk -v a="$a" -v c="$c" 'BEGIN { exit !(c < 0.95 * a) }' &&
    ok "turbulent_track: nominal damping at 0.5 um, changed at 2 mm" || nok "turbulent_track" "$a $b $c"

# --- refusals: exit 2, a message naming what and where -----------------------
refuse() { # what, expected message substring, args...
    what=$1; want=$2; shift 2
    msg=$("$M" model "$@" 2>&1 >/dev/null); st=$?
    if [ "$st" -eq 2 ] && printf '%s' "$msg" | grep -qF -- "$want"; then ok "refuses $what"
    else nok "refuses $what (status $st)" "$msg"; fi
}
printf 'K_r = 180\nKr = 3\n' > "$tmp/bad.txt"
printf 'C1 = 1e99\n' > "$tmp/range.txt"
refuse "an unknown test" "unknown test 'stifness'" stifness --freq 10
refuse "no test" "no TEST given" --freq 10
refuse "no frequencies" "no frequencies" stiffness
refuse "a bad frequency item" "--freq: item 2 'abc' is not a finite number" stiffness --freq 10,abc
refuse "a non-finite frequency" "--freq: item 1 'nan' is not a finite number" stiffness --freq nan
refuse "an empty frequency item" "--freq: item 2 '' is not a finite number" stiffness --freq 10,,20
refuse "a negative frequency" "--freq: frequency '-5' is not positive" stiffness --freq=-5
refuse "a missing value" "--bias needs a value" stiffness --freq 10 --bias
refuse "a non-finite bias" "--bias: 'inf' is not a finite number" stiffness --freq 10 --bias inf
refuse "a negative amplitude" "--amp: -1 is negative" stiffness --freq 10 --amp -1
refuse "an unknown option" "unknown option '--frequency'" stiffness --frequency 10
refuse "an extra argument" "unexpected argument 'actuator'" stiffness actuator --freq 10
refuse "an unknown effect" "unknown effect 'eddy'" actuator --freq 10 --effect eddy:tau_e=1e-3
refuse "an unknown effect parameter" "effect eddy_lag has no parameter 'tau'" actuator --freq 10 --effect eddy_lag:tau=1e-3
refuse "an effect value out of range" "outside its range" actuator --freq 10 --effect eddy_lag:tau_e=5
refuse "an amplitude-dependent effect without --amp" "--effect turbulent_track depends on the drive amplitude: give --amp > 0" stiffness --freq 10 --effect turbulent_track
refuse "bottom_out on a test predict.h does not cover" "--effect bottom_out has no closed form, and its prediction covers the stiffness, actuator and tuning tests only, not plunger" plunger --freq 10 --amp 1 --effect bottom_out
refuse "an unstable magnetic stiffness" "leaves the plunger unstable" actuator --freq 10 --bias 1.5 --effect magnetic_stiffness:k_mag=10
refuse "a bare plunger past its snap-in" "net stiffness -0.1 N/mm" plunger --freq 10 --bias 1 --effect magnetic_stiffness:k_mag=6
refuse "a malformed H(s)" "H(s) column 4: expected a number, 's' or '(' but found ')'" tuning --freq 10 --controller "(s+)"
refuse "an unbalanced H(s)" "H(s) column 12: expected an operator or ')' but found the end" tuning --freq 10 --controller "(s+90)^2/(s"
refuse "an improper H(s)" "H(s) is improper" tuning --freq 10 --controller "0.3s^2+4s+5000"
refuse "tuning without a controller" "the tuning test needs --controller" tuning --freq 10
refuse "a controller on the stiffness test" "--controller applies to the tuning and transmissibility tests, not stiffness" stiffness --freq 10 --controller 1
refuse "a bad --fs" "--fs: pre-warp frequency 'x' is not a number" tuning --freq 10 --controller 1 --fs 1000:x
refuse "a pre-warp at Nyquist" "pre-warp frequency 500 Hz is not in" tuning --freq 10 --controller 1 --fs 1000:500
refuse "a malformed --design" "--design: '0.6:35' is not ZETA:F1:F2[:ORDER]" tuning --freq 40 --design 0.6:35
refuse "--design with --controller" "--design and --controller exclude each other" tuning --freq 40 --design 0.6:35:60 --controller 1
refuse "--design on the actuator test" "--design applies to the tuning and transmissibility tests, not actuator" actuator --freq 40 --design 0.6:35:60
refuse "a bad design band" "--design 0.6:60:35: design: band [60, 35] Hz is not 0 < f1 < f2" tuning --freq 40 --design 0.6:60:35
refuse "--json with --csv" "--json and --csv exclude each other" stiffness --freq 10 --json --csv
refuse "an unreadable params file" "--params: cannot read $tmp/none.txt: No such file or directory" stiffness --freq 10 --params "$tmp/none.txt"
refuse "an unknown parameter in the file" "--params: $tmp/bad.txt:2: unknown parameter 'Kr'" stiffness --freq 10 --params "$tmp/bad.txt"
refuse "a parameter out of range" "$tmp/range.txt" stiffness --freq 10 --params "$tmp/range.txt"
refuse "a bad --freq-range" "--freq-range: N '2.5' is not a whole number" stiffness --freq-range 10:20:2.5
refuse "a bad spacing" "--freq-range: spacing 'exp' is not log or lin" stiffness --freq-range 10:20:3:exp

"$M" model --help >/dev/null 2>&1 && ok "--help exits 0" || nok "--help"
exit $bad
