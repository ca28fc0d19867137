#!/bin/sh
# Print the Debian mirror the host's apt already uses, for docker/base.sh's debootstrap:
#
#   docker/debian-mirror.sh [FILE...]   # default: /etc/apt/sources.list, sources.list.d/*
#
# Reads one-line sources (`deb [opts] URI SUITE COMP...`, *.list) and deb822 stanzas
# (Types/URIs/Suites/Enabled, *.sources); the first enabled `deb` entry with a suite named
# after a Debian release (bookworm, stable, sid, ...: the archive itself, not the
# `bookworm-security` archive, a third-party `nodistro` or an Ubuntu `jammy`) over http,
# https or file gives the URI. Prints nothing and exits 1 when
# the host has none (not a Debian host): set DEBIAN_MIRROR for base.sh then.
set -eu
if [ "$#" -eq 0 ]; then
    set -- /etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources
fi
for f in "$@"; do [ -r "$f" ] && printf '%s\n' "$f"; done | {
    files=$(cat)
    [ -n "$files" ] || exit 1
    # shellcheck disable=SC2086  # one path a line, no spaces in apt's file names
    awk '
    function debian(suite,  s) {
        s = suite; sub(/\/$/, "", s)
        return s ~ /^(buzz|rex|bo|hamm|slink|potato|woody|sarge|etch|lenny|squeeze|wheezy|jessie|stretch|buster|bullseye|bookworm|trixie|forky|duke|sid|stable|testing|unstable|oldstable|oldoldstable|experimental)$/
    }
    function usable(uri) { return uri ~ /^(https?|file):/ }
    function found(uri) { sub(/\/+$/, "", uri); print uri; done = 1; exit 0 }
    function stanza(  i, n, u, s) {   # the deb822 stanza read so far
        if (types ~ /(^| )deb( |$)/ && tolower(enabled) != "no") {
            n = split(suites, s, " ")
            for (i = 1; i <= n; i++) if (debian(s[i])) break
            if (i <= n) { split(uris, u, " "); if (usable(u[1])) found(u[1]) }
        }
        types = uris = suites = enabled = ""
    }
    FNR == 1 { stanza() }
    FILENAME ~ /\.sources$/ {
        if ($0 ~ /^[ \t]*$/) { stanza(); next }
        if ($0 ~ /^#/) next
        key = tolower($1); val = $0; sub(/^[^:]*:[ \t]*/, "", val)
        if (key == "types:") types = val
        else if (key == "uris:") uris = val
        else if (key == "suites:") suites = val
        else if (key == "enabled:") enabled = val
        next
    }
    $1 == "deb" {   # one-line: deb [options] URI SUITE COMPONENT...
        i = 2
        if ($i ~ /^\[/) { while (i <= NF && $i !~ /\]$/) i++; i++ }
        if (usable($i) && debian($(i + 1))) found($i)
    }
    END { if (!done) { stanza(); if (!done) exit 1 } }
    ' $files
}
