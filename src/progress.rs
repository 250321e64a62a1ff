//! Progress of long work (planning, tuning, runs) reported to whoever shows it. The CLI installs
//! an [`Observer`] that draws terminal bars; a library caller or a test installs none, and a
//! [`Task`] then costs one check per update.

use std::sync::OnceLock;

/// Receives the tasks as they start.
pub trait Observer: Send + Sync {
    /// A task named `name` starts with `total` units of work (`None`: not known ahead).
    fn start(&self, name: &str, total: Option<u64>) -> Box<dyn Sink>;
}

/// One task's updates; dropped when the task ends.
pub trait Sink: Send + Sync {
    /// `done` units of the total are done.
    fn set(&self, done: u64);
    /// The task's line now reads `text` (e.g. a count of failures).
    fn message(&self, _text: &str) {}
}

static OBSERVER: OnceLock<Box<dyn Observer>> = OnceLock::new();

/// Installs the process's observer; false if one was installed before (it stays).
pub fn install(observer: Box<dyn Observer>) -> bool {
    OBSERVER.set(observer).is_ok()
}

/// A task in progress (reports nothing when no observer is installed).
pub struct Task(Option<Box<dyn Sink>>);

impl Task {
    /// Starts a task of `total` units (`None`: unknown, shown as a spinner with elapsed time).
    pub fn start(name: &str, total: Option<u64>) -> Task {
        Task(OBSERVER.get().map(|o| o.start(name, total)))
    }

    /// `done` units are done.
    pub fn set(&self, done: u64) {
        if let Some(s) = &self.0 {
            s.set(done);
        }
    }

    /// Replaces the task's message.
    pub fn message(&self, text: &str) {
        if let Some(s) = &self.0 {
            s.message(text);
        }
    }
}
