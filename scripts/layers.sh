#!/bin/sh
# layers.sh - the layering walls (README.md, Layout; docs/architecture.md),
# checked mechanically.  Run from the top of the tree (make layers does).
#
# Folders are layers and data goes one way: core/ is pure computation and
# includes nothing of the others; drivers/ and db/ include only core/ (and
# themselves); app/ includes anything but ui/; ui/ writes nothing to the
# store itself (every write is a call into app/, which queues it for the
# writer thread) and never includes the writer (db/ingest.h).  Only db/
# speaks SQL, only drivers/ touches ports, only ui/ draws; library code
# never prints or exits.  Nothing in the tree names a path of the machine
# it was written on.  Prints each breach with its file and line and fails.
bad=0
breach() { # folder, regex, what
    # comment lines (usage examples in headers) do not count
    hits=$(grep -nE "$2" "$1"/*.[ch] 2>/dev/null | grep -vE '^[^:]+:[0-9]+:[[:space:]]*(\*|//|/\*)')
    if [ -n "$hits" ]; then
        echo "layering: $1/ $3:"; echo "$hits" | sed 's/^/  /'; bad=1
    fi
}
# ---- the system's headers: who may do I/O of which kind
breach core '#include *[<"](n?curses|ncursesw/|sqlite3|libserialport|termios|unistd|fcntl|pthread)' 'includes an I/O header'
breach core '\b(printf|fprintf|puts|fopen|exit|abort|malloc_stats) *\(' 'prints, opens files or exits'
breach db '#include *[<"](n?curses|ncursesw/|libserialport|termios)' 'includes curses or serial headers'
breach drivers '#include *[<"](n?curses|ncursesw/|sqlite3)' 'includes curses or SQLite headers'
breach app '#include *[<"](n?curses|ncursesw/|sqlite3|libserialport|termios)' 'includes curses, SQLite or serial headers'
breach ui '#include *[<"](sqlite3|libserialport|termios)' 'speaks SQL or serial directly'
breach drivers '\b(printf|fprintf|puts|exit) *\(' 'prints or exits (only main and ui/ talk to the user)'
breach db '\b(printf|fprintf|puts|exit) *\(' 'prints or exits (only main and ui/ talk to the user)'
# firmware/ runs on a bare microcontroller: no OS, no host libraries
breach firmware '#include *[<"](n?curses|ncursesw/|sqlite3|libserialport|termios|unistd|fcntl|pthread|poll|gsl/)' 'includes a host-only header'
breach app '\b(printf|fprintf|puts|exit) *\(' 'prints or exits (only main and ui/ talk to the user)'
# ---- the project's own layers: includes go down, never up or sideways
breach core '#include *"(drivers|db|app|ui)/' 'includes a layer above the core'
breach drivers '#include *"(db|app|ui)/' 'includes something other than core/ and drivers/'
breach db '#include *"(drivers|app|ui)/' 'includes something other than core/ and db/'
breach app '#include *"ui/' 'includes the ui (the app hands the screen snapshots; it never calls up)'
# ---- the screen only reads: writes are the app's
breach ui '\bstore_(add|adopt|put|set|begin|commit|import|delete|update)[a-z_]* *\(' \
    'calls a store writer (ask app/: shell_add_note, shell_adopt_diagnosis, records_*)'
breach ui '#include *"db/ingest\.h"' 'includes the writer thread (db/ingest.h: the app owns it)'
# ---- the tree stands alone: no path of this machine, no reference folder
# (an absolute path: one that starts a word, not "$tmp/work/"; the patterns
# are spelled in pieces so that this file does not name them)
at="(^|[[:space:]\"'=(:<,])"; w="$at/wo""rk/"; h="$at/ho""me/"; s='\.\./sha''red'
if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
    files=$(git ls-files -co --exclude-standard)
else
    files=$(find . -type f ! -path './.git/*' ! -path './build*' ! -name mountlab | sed 's|^\./||')
fi
hits=$(echo "$files" | tr '\n' '\0' | xargs -0 grep -nIE "$w|$h|$s" 2>/dev/null)
if [ -n "$hits" ]; then
    echo "layering: the tree names a path of this machine or the reference folder:"
    echo "$hits" | sed 's/^/  /'; bad=1
fi
[ $bad -eq 0 ] && echo "layering: walls intact"
exit $bad
