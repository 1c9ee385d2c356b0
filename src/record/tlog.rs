//! The `.tlog`

use super::*;

/// Synchronous `.tlog` writer over any `Write` (a file, a `Vec<u8>` in tests).
#[derive(Debug)]
pub struct TlogWriter<W: Write> {
    out: BufWriter<W>,
    last_us: u64,
    frames: u64,
    skipped: u64,
    bytes: u64,
}

impl TlogWriter<File> {
    /// Creates (truncates) a tlog file.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, RecordError> {
        let path = path.as_ref();
        let f = File::create(path).map_err(io_err("create", path))?;
        Ok(Self::new(f))
    }
}

impl<W: Write> TlogWriter<W> {
    /// Wraps a writer.
    pub fn new(w: W) -> Self {
        Self {
            out: BufWriter::new(w),
            last_us: 0,
            frames: 0,
            skipped: 0,
            bytes: 0,
        }
    }

    /// Appends one packet in its [`tlog_form`]; the timestamp is raised to the previous one if
    /// it went back. Returns the timestamp written, or `None` if the frame was left out (not
    /// one complete, valid frame of a known message: see the module docs).
    pub fn write(&mut self, timestamp_us: u64, raw: &[u8]) -> io::Result<Option<u64>> {
        let Some(bytes) = tlog_form(raw) else {
            self.skipped += 1;
            return Ok(None);
        };
        let ts = timestamp_us.max(self.last_us);
        self.out.write_all(&ts.to_be_bytes())?;
        self.out.write_all(&bytes)?;
        self.last_us = ts;
        self.frames += 1;
        self.bytes += 8 + bytes.len() as u64;
        Ok(Some(ts))
    }

    /// Bytes written so far (timestamps and frames).
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Frames left out so far (not valid frames of known messages).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Pushes buffered bytes to the underlying writer.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// Packets written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Flushes and returns the underlying writer.
    pub fn into_inner(self) -> io::Result<W> {
        self.out.into_inner().map_err(|e| e.into_error())
    }
}

/// Shortest frame pymavlink reads correctly after a MAVLink 2 frame (it asks for a MAVLink 2
/// header and CRC, 12 bytes, before looking at the next frame's length).
pub(super) const MIN_TLOG_FRAME: usize = 12;

/// The bytes a frame is recorded as in a tlog, or `None` if it must be left out: `raw` must be
/// exactly one frame (length from its header), MAVLink 2 incompatibility flags only "signed",
/// a message id the dialect knows, a good CRC and a payload that parses. Short MAVLink 1 frames
/// come back re-encoded as MAVLink 2 (see the module docs); everything else unchanged.
pub fn tlog_form(raw: &[u8]) -> Option<Cow<'_, [u8]>> {
    let (&stx, rest) = raw.split_first()?;
    let &len = rest.first()?;
    let payload_len = usize::from(len);
    let (version, header, msg_id, total) = match stx {
        0xFE => {
            let id = u32::from(*raw.get(5)?);
            (MavlinkVersion::V1, 6, id, 6 + payload_len + 2)
        }
        0xFD => {
            let flags = *raw.get(2)?;
            if flags & !1 != 0 {
                return None;
            }
            let id = u32::from_le_bytes([*raw.get(7)?, *raw.get(8)?, *raw.get(9)?, 0]);
            let sig = if flags & 1 != 0 { 13 } else { 0 };
            (MavlinkVersion::V2, 10, id, 10 + payload_len + 2 + sig)
        }
        _ => return None,
    };
    if raw.len() != total || !is_known(msg_id) {
        return None;
    }
    let body = header + payload_len;
    let extra = MavMessage::extra_crc(msg_id);
    let crc = u16::from_le_bytes([raw[body], raw[body + 1]]);
    if calculate_crc(&raw[1..body], extra) != crc {
        return None;
    }
    MavMessage::parse(version, msg_id, &raw[header..body]).ok()?;
    if total >= MIN_TLOG_FRAME {
        return Some(Cow::Borrowed(raw));
    }
    // MAVLink 1 (a MAVLink 2 frame is never this short): same sender, sequence and payload.
    let mut v2 = Vec::with_capacity(10 + payload_len + 2);
    v2.extend_from_slice(&[0xFD, len, 0, 0, raw[2], raw[3], raw[4], raw[5], 0, 0]);
    v2.extend_from_slice(&raw[header..body]);
    let crc = calculate_crc(&v2[1..], extra);
    v2.extend_from_slice(&crc.to_le_bytes());
    Some(Cow::Owned(v2))
}

/// One packet read back from a tlog.
#[derive(Debug, Clone)]
pub struct TlogEntry {
    /// Microseconds since the Unix epoch.
    pub timestamp_us: u64,
    /// The frame (raw bytes, header, parsed message if known).
    pub frame: Frame,
}

/// Streaming `.tlog` reader; yields entries until the end or the first corrupt entry.
#[derive(Debug)]
pub struct TlogReader<R: Read> {
    input: BufReader<R>,
    path: PathBuf,
    offset: u64,
    decoder: FrameDecoder,
    failed: bool,
}

impl TlogReader<File> {
    /// Opens a tlog file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, RecordError> {
        let path = path.as_ref();
        let f = File::open(path).map_err(io_err("open", path))?;
        Ok(Self::new(f, path))
    }
}

impl<R: Read> TlogReader<R> {
    /// Reads from any reader; `name` is used in error messages.
    pub fn new(r: R, name: impl AsRef<Path>) -> Self {
        Self {
            input: BufReader::new(r),
            path: name.as_ref().to_path_buf(),
            offset: 0,
            decoder: FrameDecoder::new(),
            failed: false,
        }
    }

    fn corrupt(&mut self, offset: u64, reason: impl Into<String>) -> RecordError {
        self.failed = true;
        RecordError::CorruptTlog {
            path: self.path.clone(),
            offset,
            reason: reason.into(),
        }
    }

    fn read_entry(&mut self) -> Result<Option<TlogEntry>, RecordError> {
        let start = self.offset;
        let mut ts = [0u8; 8];
        // Distinguish a clean end (no bytes) from a cut timestamp.
        let mut got = 0;
        while got < 8 {
            let n = self
                .input
                .read(&mut ts[got..])
                .map_err(io_err("read", &self.path))?;
            if n == 0 {
                if got == 0 {
                    return Ok(None);
                }
                return Err(self.corrupt(start, "file ends inside a timestamp"));
            }
            got += n;
        }
        let mut head = [0u8; 3];
        if self.input.read_exact(&mut head).is_err() {
            return Err(self.corrupt(start, "file ends before the frame header"));
        }
        let len = match head[0] {
            0xFE => 6 + usize::from(head[1]) + 2,
            0xFD => 10 + usize::from(head[1]) + 2 + if head[2] & 1 != 0 { 13 } else { 0 },
            b => return Err(self.corrupt(start, format!("byte 0x{b:02X} is not a MAVLink marker"))),
        };
        let mut raw = vec![0u8; len];
        raw[..3].copy_from_slice(&head);
        if self.input.read_exact(&mut raw[3..]).is_err() {
            return Err(self.corrupt(start, "file ends inside a frame"));
        }
        self.offset += 8 + len as u64;
        let mut frames = Vec::with_capacity(1);
        self.decoder.decode_datagram(&raw, &mut frames);
        match frames.pop() {
            Some(frame) if frames.is_empty() && frame.raw.len() == len => Ok(Some(TlogEntry {
                timestamp_us: u64::from_be_bytes(ts),
                frame,
            })),
            _ => Err(self.corrupt(start, "not a valid MAVLink frame (CRC or header)")),
        }
    }
}

impl<R: Read> Iterator for TlogReader<R> {
    type Item = Result<TlogEntry, RecordError>;
    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        self.read_entry().transpose()
    }
}

/// Reads a whole tlog file.
pub fn read_tlog(path: impl AsRef<Path>) -> Result<Vec<TlogEntry>, RecordError> {
    TlogReader::open(path)?.collect()
}

pub(super) enum TlogMsg {
    Frame(u64, RawFrame),
    Close,
}

/// Cloneable handle that queues frames for a [`TlogRecorder`]; never blocks. If the queue is
/// full (the disk cannot keep up) the frame is dropped and counted.
#[derive(Clone)]
pub struct TlogSink {
    tx: mpsc::Sender<TlogMsg>,
    dropped: Arc<AtomicU64>,
    failed: Arc<std::sync::Mutex<Option<String>>>,
}

impl std::fmt::Debug for TlogSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TlogSink")
            .field("dropped", &self.dropped())
            .finish()
    }
}

impl TlogSink {
    /// Records a frame, timestamped now.
    pub fn record(&self, raw: &RawFrame) {
        self.record_at(unix_micros_now(), raw);
    }

    /// Records a frame with a given timestamp (µs since the Unix epoch).
    pub fn record_at(&self, timestamp_us: u64, raw: &RawFrame) {
        if self
            .tx
            .try_send(TlogMsg::Frame(timestamp_us, raw.clone()))
            .is_err()
        {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Frames dropped so far (queue full, or recorder finished).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Why the recorder stopped writing (disk full, file gone), once it has; it records
    /// nothing more after that, so the file ends at the last good entry.
    pub fn failed(&self) -> Option<String> {
        self.failed.lock().ok().and_then(|g| g.clone())
    }
}

/// What a finished recorder wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TlogSummary {
    /// Packets written.
    pub frames: u64,
    /// Packets dropped because the queue was full.
    pub dropped: u64,
    /// Frames left out because a tlog reader could not frame them ([`tlog_form`]).
    pub skipped: u64,
}

/// Background `.tlog` recorder: a thread owning the file, fed through [`TlogSink`]s.
#[derive(Debug)]
pub struct TlogRecorder {
    sink: TlogSink,
    done: oneshot::Receiver<Result<(u64, u64), RecordError>>,
}

/// Queue length of the recorder (frames): over a second of a 250-vehicle fleet at 50 Hz.
pub(super) const TLOG_QUEUE: usize = 65_536;

/// How often the recorder thread drains its queue to the file.
pub(super) const TLOG_POLL: Duration = Duration::from_millis(20);

/// Largest tlog the daemon writes ([`TlogRecorder::create`]): about 7 days of one vehicle at
/// the ~6.8 kB per flight second measured (BENCHMARKS.md "Robustness"), so that a patrol left
/// running cannot fill the disk with traffic alone.
pub const TLOG_MAX_BYTES: u64 = 4 << 30;

impl TlogRecorder {
    /// Creates the file and starts the writer thread; recording stops at [`TLOG_MAX_BYTES`].
    pub fn create(path: impl AsRef<Path>) -> Result<Self, RecordError> {
        Self::create_capped(path, TLOG_MAX_BYTES)
    }

    /// Like [`create`](Self::create) with a size cap of `max_bytes`: the entry that would
    /// pass it and everything after are dropped, and [`TlogSink::failed`] says so.
    pub fn create_capped(path: impl AsRef<Path>, max_bytes: u64) -> Result<Self, RecordError> {
        let path = path.as_ref().to_path_buf();
        let mut writer = TlogWriter::create(&path)?;
        let (tx, mut rx) = mpsc::channel::<TlogMsg>(TLOG_QUEUE);
        let (done_tx, done) = oneshot::channel();
        let thread_path = path.clone();
        let failed = Arc::new(std::sync::Mutex::new(None::<String>));
        let failed_w = failed.clone();
        std::thread::Builder::new()
            .name("tlog".into())
            .spawn(move || {
                let result: Result<(u64, u64), RecordError> = (|| {
                    let werr = |source| RecordError::Io {
                        action: "write",
                        path: thread_path.clone(),
                        source,
                    };
                    // Polled, not woken per frame: a sender never pays for waking this
                    // thread, and the file gets one write per poll instead of one per frame.
                    let mut closing = false;
                    let mut capped = false;
                    while !closing {
                        let mut wrote = false;
                        loop {
                            match rx.try_recv() {
                                Ok(TlogMsg::Frame(..)) if capped => {}
                                Ok(TlogMsg::Frame(ts, raw)) => {
                                    // + 4: a short MAVLink 1 frame grows into MAVLink 2.
                                    if writer.bytes() + 8 + raw.len() as u64 + 4 > max_bytes {
                                        capped = true;
                                        if let Ok(mut g) = failed_w.lock() {
                                            *g = Some(format!(
                                                "{} reached its size cap of {max_bytes} bytes: \
                                                 traffic no longer recorded",
                                                thread_path.display()
                                            ));
                                        }
                                        continue;
                                    }
                                    wrote |= writer.write(ts, &raw).map_err(werr)?.is_some();
                                }
                                Ok(TlogMsg::Close) | Err(TryRecvError::Disconnected) => {
                                    closing = true;
                                    break;
                                }
                                Err(TryRecvError::Empty) => break,
                            }
                        }
                        if wrote {
                            writer.flush().map_err(werr)?;
                        }
                        if !closing {
                            std::thread::sleep(TLOG_POLL);
                        }
                    }
                    writer.flush().map_err(werr)?;
                    Ok((writer.frames(), writer.skipped()))
                })();
                if let Err(e) = &result {
                    if let Ok(mut g) = failed_w.lock() {
                        *g = Some(e.to_string());
                    }
                }
                let _ = done_tx.send(result);
            })
            .map_err(io_err("start a recorder for", &path))?;
        Ok(Self {
            sink: TlogSink {
                tx,
                dropped: Arc::new(AtomicU64::new(0)),
                failed,
            },
            done,
        })
    }

    /// A sink to give to the hub (and anything else that should be recorded).
    pub fn sink(&self) -> TlogSink {
        self.sink.clone()
    }

    /// Writes everything queued so far, flushes, closes the file. Frames recorded after this
    /// are dropped (and counted by their sinks).
    pub async fn finish(self) -> Result<TlogSummary, RecordError> {
        // A full queue must not lose the Close: wait for room.
        let _ = self.sink.tx.send(TlogMsg::Close).await;
        let (frames, skipped) = self.done.await.map_err(|_| RecordError::RecorderGone)??;
        Ok(TlogSummary {
            frames,
            dropped: self.sink.dropped(),
            skipped,
        })
    }
}
