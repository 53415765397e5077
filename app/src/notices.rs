//! Notices: short messages to the artist (what was opened, what failed), shown in the status
//! bar until dismissed or replaced. Errors stay until dismissed; an informational notice gives
//! way to the next notice, and to the next change of the sketch.

/// How serious a notice is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Severity {
    /// Something went as asked.
    Info,
    /// Something could not be done; the app carries on.
    Error,
}

/// A message shown in the status bar until dismissed or replaced.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Notice {
    /// How serious it is.
    pub severity: Severity,
    /// The message.
    pub text: String,
}

impl Notice {
    /// An informational notice.
    pub fn info(text: impl Into<String>) -> Notice {
        Notice {
            severity: Severity::Info,
            text: text.into(),
        }
    }

    /// An error notice.
    pub fn error(text: impl Into<String>) -> Notice {
        Notice {
            severity: Severity::Error,
            text: text.into(),
        }
    }
}

/// The notices being shown, oldest first; the status bar shows the newest.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Notices {
    list: Vec<Notice>,
}

impl Notices {
    /// Most notices kept.
    pub const MAX_KEPT: usize = 3;

    /// The notices `list`, as given.
    pub fn new(list: Vec<Notice>) -> Notices {
        Notices { list }
    }

    /// Adds `notice`; informational notices already shown give way to it.
    pub fn push(&mut self, notice: Notice) {
        self.drop_info();
        self.list.push(notice);
        if self.list.len() > Self::MAX_KEPT {
            self.list.remove(0);
        }
    }

    /// Shows `notice` alone: what was shown before is over (a new database is loading).
    pub fn replace_all(&mut self, notice: Notice) {
        self.list = vec![notice];
    }

    /// Drops the informational notices, keeping the errors.
    pub fn drop_info(&mut self) {
        self.list.retain(|n| n.severity == Severity::Error);
    }

    /// Dismisses the newest notice.
    pub fn dismiss_newest(&mut self) {
        self.list.pop();
    }

    /// The notice shown, the newest.
    pub fn newest(&self) -> Option<&Notice> {
        self.list.last()
    }

    /// Every notice kept, oldest first.
    pub fn all(&self) -> &[Notice] {
        &self.list
    }

    /// True when there is nothing to show.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_stay_and_information_gives_way() {
        let mut notices = Notices::new(vec![Notice::info("hello")]);
        notices.push(Notice::error("e1"));
        assert_eq!(notices.all(), [Notice::error("e1")]);
        notices.push(Notice::info("i"));
        notices.push(Notice::error("e2"));
        notices.push(Notice::error("e3"));
        notices.push(Notice::error("e4"));
        let texts: Vec<&str> = notices.all().iter().map(|n| n.text.as_str()).collect();
        assert_eq!(texts, ["e2", "e3", "e4"]);
        notices.replace_all(Notice::info("opening"));
        assert_eq!(notices.newest(), Some(&Notice::info("opening")));
        notices.dismiss_newest();
        assert!(notices.is_empty());
    }
}
