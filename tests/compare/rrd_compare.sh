#!/usr/bin/env bash
# rrd_compare.sh A B: the recordings hold the same data, but for the /summary text (timings)
a=$1; b=$2; t=$(mktemp -d)
rerun rrd optimize "$a" --max-rows 1000000000 --max-size 10GiB -o $t/a.rrd >/dev/null 2>&1
rerun rrd optimize "$b" --max-rows 1000000000 --max-size 10GiB -o $t/b.rrd >/dev/null 2>&1
if (cd $t && rerun rrd compare --unordered a.rrd b.rrd > out.txt 2>&1); then echo "same: $a"; rm -rf $t; exit 0; fi
paths=$(grep -o "rerun:entity_path: [^ ]*" $t/out.txt | sort -u | tr '\n' ' ')
n=$(grep -o "[0-9]* chunk(s)" $t/out.txt | tr '\n' ' ')
if [ "$paths" = "rerun:entity_path: /summary " ] || [ "$paths" = "rerun:entity_path: /summary rerun:entity_path: /summary " ]; then echo "same but the /summary text ($n): $a"; else echo "DIFF ($n) $paths: $a"; fi
rm -rf $t
