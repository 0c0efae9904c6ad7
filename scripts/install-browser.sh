#!/bin/sh
# Installs Debian's Chromium for the replay page's browser tests (tests/observe/test_view.py).
#
# Those tests drive /usr/bin/chromium with Playwright (the dev extra); they never download
# Playwright's own browsers. Where Chromium cannot be installed here (not root, no apt-get),
# this prints one line saying what to install and exits 0: the browser tests then skip.
set -u

have_chromium() {
    [ -x "${SUBSUME_CHROMIUM:-/usr/bin/chromium}" ] || command -v chromium >/dev/null 2>&1
}

if have_chromium; then
    exit 0
fi
if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "install-browser: Chromium is missing; install Debian's 'chromium' package (sudo apt-get install chromium) to run the browser tests, which skip until then"
    exit 0
fi

export DEBIAN_FRONTEND=noninteractive
install() {
    apt-get install -y -q --no-install-recommends chromium fonts-liberation >/dev/null
}
echo "install-browser: installing Debian's chromium with apt-get"
if ! install; then
    # A fresh system has no package lists yet.
    apt-get update -q >/dev/null && install
fi
if have_chromium; then
    exit 0
fi
echo "install-browser: apt-get could not install chromium; the browser tests will skip"
exit 0
