//! A detector in a separate process, spoken to over JSON lines (see the crate documentation).

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use hacr_types::{Mask, ObjectClass, ObjectMasker, Observation, ScoredMask, TypesError};

use crate::protocol::{Reply, Request};
use crate::MaskerError;

/// An [`ObjectMasker`] backed by a detector process, started once.
#[derive(Debug)]
pub struct ExternalMasker {
    command: String,
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    next_id: u64,
}

impl ExternalMasker {
    /// Starts `program` with `args`; it must speak the crate's JSON-lines protocol.
    pub fn spawn(program: &str, args: &[String]) -> Result<ExternalMasker, MaskerError> {
        let command = std::iter::once(program.to_string())
            .chain(args.iter().cloned())
            .collect::<Vec<_>>()
            .join(" ");
        let mut child = Command::new(program)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|source| MaskerError::Spawn {
                command: command.clone(),
                source,
            })?;
        let stdin = child.stdin.take().expect("stdin is piped");
        let stdout = BufReader::new(child.stdout.take().expect("stdout is piped"));
        Ok(ExternalMasker {
            command,
            child,
            stdin,
            stdout,
            next_id: 0,
        })
    }

    fn io(&self, source: std::io::Error) -> MaskerError {
        MaskerError::Io {
            command: self.command.clone(),
            source,
        }
    }

    /// Sends one request and reads its reply.
    fn ask(&mut self, request: &Request) -> Result<Reply, MaskerError> {
        let mut line = serde_json::to_string(request).expect("a request serialises");
        line.push('\n');
        let sent = self
            .stdin
            .write_all(line.as_bytes())
            .and_then(|()| self.stdin.flush());
        let mut reply = String::new();
        let read = match sent {
            Ok(()) => self.stdout.read_line(&mut reply),
            // A closed pipe means the detector is gone: report it as an exit below.
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(0),
            Err(e) => return Err(self.io(e)),
        }
        .map_err(|e| self.io(e))?;
        if read == 0 {
            let status = match self.child.wait() {
                Ok(s) => format!(" ({s})"),
                Err(_) => String::new(),
            };
            return Err(MaskerError::Exited {
                command: self.command.clone(),
                id: request.id,
                status,
            });
        }
        let malformed = |reason: String| MaskerError::Malformed {
            command: self.command.clone(),
            id: request.id,
            reason,
            line: reply.trim_end().chars().take(120).collect(),
        };
        let mut de = serde_json::Deserializer::from_str(&reply);
        let parsed: Reply = serde_path_to_error::deserialize(&mut de)
            .map_err(|e| malformed(format!("at field {}: {}", e.path(), e.inner())))?;
        if parsed.id != request.id {
            return Err(malformed(format!(
                "field id is {}, expected {}",
                parsed.id, request.id
            )));
        }
        Ok(parsed)
    }
}

impl ObjectMasker for ExternalMasker {
    type Error = MaskerError;

    fn instances(
        &mut self,
        observation: &Observation,
        class: ObjectClass,
    ) -> Result<Vec<ScoredMask>, MaskerError> {
        let frame = &observation.rgb;
        let id = self.next_id;
        self.next_id += 1;
        let reply = self.ask(&Request::new(id, class.name(), frame))?;
        if let Some(message) = reply.error {
            return Err(MaskerError::Detector {
                command: self.command.clone(),
                id,
                message,
            });
        }
        let malformed = |reason: String| MaskerError::Malformed {
            command: self.command.clone(),
            id,
            reason,
            line: String::new(),
        };
        let Some(found) = reply.instances else {
            return Err(malformed("neither field instances nor field error".into()));
        };
        let mut masks = Vec::new();
        for (k, instance) in found.into_iter().enumerate() {
            let c = ObjectClass::from_name(&instance.class)
                .map_err(|e| malformed(format!("field instances[{k}].class: {e}")))?;
            if c != class {
                continue;
            }
            if !(0.0..=1.0).contains(&instance.score) {
                return Err(malformed(format!(
                    "field instances[{k}].score is {}, outside [0, 1]",
                    instance.score
                )));
            }
            let mask = Mask::from_runs(frame.size, &instance.runs)
                .map_err(|e: TypesError| malformed(format!("field instances[{k}].runs: {e}")))?;
            masks.push(ScoredMask {
                class: c,
                mask,
                score: instance.score,
            });
        }
        masks.sort_by(|a, b| b.score.total_cmp(&a.score));
        Ok(masks)
    }
}

impl Drop for ExternalMasker {
    fn drop(&mut self) {
        // Closing stdin asks the detector to finish; it is not left running.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
