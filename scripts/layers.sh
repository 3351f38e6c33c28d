#!/bin/sh
# layers.sh - the layering walls (README.md, Layout), checked mechanically.
# core/ is pure computation; only db/ speaks SQL; only drivers/ touches ports;
# only ui/ draws.  Prints each breach with its file and fails.
bad=0
breach() { # folder, regex, what
    # comment lines (usage examples in headers) do not count
    hits=$(grep -nE "$2" "$1"/*.[ch] 2>/dev/null | grep -vE '^[^:]+:[0-9]+:[[:space:]]*(\*|//|/\*)')
    if [ -n "$hits" ]; then
        echo "layering: $1/ $3:"; echo "$hits" | sed 's/^/  /'; bad=1
    fi
}
breach core '#include *[<"](n?curses|ncursesw/|sqlite3|libserialport|termios|unistd|fcntl|pthread)' 'includes an I/O header'
breach core '\b(printf|fprintf|puts|fopen|exit|abort|malloc_stats) *\(' 'prints, opens files or exits'
breach db '#include *[<"](n?curses|ncursesw/|libserialport|termios)' 'includes curses or serial headers'
breach drivers '#include *[<"](n?curses|ncursesw/|sqlite3)' 'includes curses or SQLite headers'
breach app '#include *[<"](n?curses|ncursesw/|sqlite3|libserialport|termios)' 'includes curses, SQLite or serial headers'
breach ui '#include *[<"](sqlite3|libserialport|termios)' 'speaks SQL or serial directly'
breach drivers '\b(printf|fprintf|puts|exit) *\(' 'prints or exits (only main and ui/ talk to the user)'
breach db '\b(printf|fprintf|puts|exit) *\(' 'prints or exits (only main and ui/ talk to the user)'
[ $bad -eq 0 ] && echo "layering: walls intact"
exit $bad
