//! A terminal read a key at a time, for the live views (`memas top` quits on `q`): standard
//! input without line buffering and echo while a [`Keys`] lives, put back as it was when it
//! drops — on every way out that unwinds, and on Ctrl-C, which stays a signal (the views
//! stop on it and drop the guard; so do SIGTERM and SIGHUP, which the views catch as they do
//! Ctrl-C). Nothing here when standard input is not a terminal, or the view runs in the
//! background. (A view stopped with Ctrl-Z comes back in the shell's mode: `q` then needs
//! Enter.)

use std::time::Duration;

/// Standard input in key-at-a-time mode; the terminal's own mode is put back on drop.
pub struct Keys {
    saved: libc::termios,
}

impl Keys {
    /// Switch standard input to key-at-a-time (no canonical mode, no echo; signals kept), or
    /// `None` when it is not a terminal or this process is not in its foreground.
    pub fn new() -> Option<Keys> {
        // SAFETY: isatty and tcgetpgrp take a descriptor, getpgrp nothing; tcgetattr writes
        // the `termios` we own (zeroed, a valid value of the plain C struct) and tcsetattr
        // reads one; neither keeps a pointer past the call.
        unsafe {
            // a view in the background (`memas top &`) leaves the terminal alone: changing
            // its mode from there would stop the view (SIGTTOU)
            if libc::isatty(libc::STDIN_FILENO) != 1
                || libc::tcgetpgrp(libc::STDIN_FILENO) != libc::getpgrp()
            {
                return None;
            }
            let mut saved: libc::termios = std::mem::zeroed();
            if libc::tcgetattr(libc::STDIN_FILENO, &mut saved) != 0 {
                return None;
            }
            let mut raw = saved;
            raw.c_lflag &= !(libc::ICANON | libc::ECHO);
            raw.c_cc[libc::VMIN] = 1;
            raw.c_cc[libc::VTIME] = 0;
            if libc::tcsetattr(libc::STDIN_FILENO, libc::TCSANOW, &raw) != 0 {
                return None;
            }
            Some(Keys { saved })
        }
    }

    /// The key pressed within `wait`, if one was (its first byte).
    pub fn key(&self, wait: Duration) -> Option<u8> {
        let mut fd = libc::pollfd {
            fd: libc::STDIN_FILENO,
            events: libc::POLLIN,
            revents: 0,
        };
        let ms = wait.as_millis().min(i32::MAX as u128) as libc::c_int;
        let mut b = 0u8;
        // SAFETY: poll reads and writes the one `pollfd` we own for the length 1 we pass; read
        // writes at most 1 byte into `b`, which lives across the call.
        let (polled, n) = unsafe {
            let polled = libc::poll(&mut fd, 1, ms);
            if polled != 1 || fd.revents & libc::POLLIN == 0 {
                (polled, 0)
            } else {
                (
                    polled,
                    libc::read(libc::STDIN_FILENO, (&mut b as *mut u8).cast(), 1),
                )
            }
        };
        if n == 1 {
            return Some(b);
        }
        if polled == 1 {
            // a hung-up terminal is always "ready" and gives nothing: wait as asked, not spin
            std::thread::sleep(wait);
        }
        None
    }
}

impl Drop for Keys {
    fn drop(&mut self) {
        // SAFETY: tcsetattr reads the `termios` saved by `new`, which we own.
        unsafe {
            libc::tcsetattr(libc::STDIN_FILENO, libc::TCSANOW, &self.saved);
        }
    }
}
