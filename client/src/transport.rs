//! The client's TCP connection: `TCP_NODELAY`, and a request's HEADERS frame held back by one
//! scheduler turn so that it leaves in one segment with the request's DATA.
//!
//! hyper's HTTP/2 client queues a request's HEADERS frame and hands its body to a separate task,
//! which can only queue the DATA frame once the connection task has granted it send capacity. The
//! connection task therefore writes HEADERS alone and DATA in a second `writev`, and the server
//! can wake (and read) twice for one unary call. [`Coalesce`] answers a write that is exactly one
//! HEADERS frame without END_STREAM (a body follows) with `Pending` and an immediate wake-up: the
//! body task, woken by the capacity grant, runs in between and queues its DATA, and the
//! connection task then writes HEADERS and DATA together. Any other write (DATA of a stream,
//! several frames, TLS records) goes straight through, so streaming steps pay nothing.

use std::future::Future;
use std::io;
use std::pin::Pin;
use std::task::{Context, Poll};

use hyper_util::rt::TokioIo;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpStream;
use tonic::transport::Uri;

/// A stream that holds a lone request HEADERS frame back by one turn (see the module
/// documentation).
#[derive(Debug)]
pub struct Coalesce<T> {
    inner: T,
    /// The write now pending has already been held once.
    yielded: bool,
}

/// HTTP/2 frame type of HEADERS, and its END_STREAM flag.
const HEADERS: u8 = 0x1;
const END_STREAM: u8 = 0x1;

/// True when `first` (the first buffer of a write of `total` bytes) is exactly one HEADERS frame
/// without END_STREAM: a request whose body has not been queued yet.
fn lone_open_headers(first: &[u8], total: usize) -> bool {
    if first.len() < 9 {
        return false;
    }
    let len = u32::from_be_bytes([0, first[0], first[1], first[2]]) as usize;
    first[3] == HEADERS && first[4] & END_STREAM == 0 && 9 + len == total
}

impl<T> Coalesce<T> {
    /// Wrap `inner`.
    pub fn new(inner: T) -> Self {
        Self {
            inner,
            yielded: false,
        }
    }

    /// Hold a lone open HEADERS frame once: `Pending`, with the task woken at once.
    fn hold(&mut self, cx: &mut Context<'_>, first: &[u8], total: usize) -> bool {
        if self.yielded || !lone_open_headers(first, total) {
            self.yielded = false;
            return false;
        }
        self.yielded = true;
        cx.waker().wake_by_ref();
        true
    }
}

impl<T: AsyncRead + Unpin> AsyncRead for Coalesce<T> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for Coalesce<T> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        if self.hold(cx, buf, buf.len()) {
            return Poll::Pending;
        }
        Pin::new(&mut self.inner).poll_write(cx, buf)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let total = bufs.iter().map(|b| b.len()).sum();
        let first = bufs
            .iter()
            .find(|b| !b.is_empty())
            .map_or(&[][..], |b| &b[..]);
        if self.hold(cx, first, total) {
            return Poll::Pending;
        }
        Pin::new(&mut self.inner).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// Connects to the URI's host and port over TCP with `TCP_NODELAY`, wrapped in [`Coalesce`].
#[derive(Clone, Copy, Debug, Default)]
pub struct Connector;

impl tower_service::Service<Uri> for Connector {
    type Response = TokioIo<Coalesce<TcpStream>>;
    type Error = io::Error;
    type Future = Pin<Box<dyn Future<Output = io::Result<Self::Response>> + Send>>;

    fn poll_ready(&mut self, _cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Poll::Ready(Ok(()))
    }

    fn call(&mut self, uri: Uri) -> Self::Future {
        Box::pin(async move {
            let host = uri
                .host()
                .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "no host in URL"))?;
            // `[::1]` in a URL is the host `::1`.
            let host = host.trim_start_matches('[').trim_end_matches(']');
            let port = uri.port_u16().unwrap_or(match uri.scheme_str() {
                Some("https") => 443,
                _ => 80,
            });
            let stream = TcpStream::connect((host, port)).await?;
            stream.set_nodelay(true)?;
            Ok(TokioIo::new(Coalesce::new(stream)))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::AsyncWriteExt;

    /// A frame header: length, type, flags, stream 1.
    fn frame(kind: u8, flags: u8, payload: usize) -> Vec<u8> {
        let mut f = vec![
            (payload >> 16) as u8,
            (payload >> 8) as u8,
            payload as u8,
            kind,
            flags,
            0,
            0,
            0,
            1,
        ];
        f.resize(9 + payload, 0xab);
        f
    }

    #[test]
    fn only_a_lone_headers_frame_without_end_stream_is_held() {
        let h = frame(HEADERS, 0x4, 25);
        assert!(lone_open_headers(&h, h.len()));
        // END_STREAM: no body follows.
        let h_eos = frame(HEADERS, 0x4 | END_STREAM, 25);
        assert!(!lone_open_headers(&h_eos, h_eos.len()));
        // DATA of a stream.
        let d = frame(0x0, 0, 94);
        assert!(!lone_open_headers(&d, d.len()));
        // HEADERS followed by more bytes (DATA already queued).
        assert!(!lone_open_headers(&h, h.len() + d.len()));
        // too short to be a frame
        assert!(!lone_open_headers(&h[..5], 5));
    }

    #[tokio::test]
    async fn a_held_write_is_written_on_the_next_poll_and_nothing_is_lost() {
        let (a, mut b) = tokio::io::duplex(4096);
        let mut c = Coalesce::new(a);
        let h = frame(HEADERS, 0x4, 25);
        // The first poll of a lone HEADERS write is Pending and wakes the task at once.
        let waker = std::task::Waker::noop();
        let mut cx = Context::from_waker(waker);
        assert!(Pin::new(&mut c).poll_write(&mut cx, &h).is_pending());
        // The next poll writes it.
        match Pin::new(&mut c).poll_write(&mut cx, &h) {
            Poll::Ready(Ok(n)) => assert_eq!(n, h.len()),
            other => panic!("second poll: {other:?}"),
        }
        // DATA goes straight through, as does a second HEADERS-then-DATA write.
        let d = frame(0x0, END_STREAM, 94);
        match Pin::new(&mut c).poll_write(&mut cx, &d) {
            Poll::Ready(Ok(n)) => assert_eq!(n, d.len()),
            other => panic!("data: {other:?}"),
        }
        let both = [h.clone(), d.clone()].concat();
        c.write_all(&both).await.expect("write");
        c.flush().await.expect("flush");
        drop(c);
        let mut got = Vec::new();
        tokio::io::AsyncReadExt::read_to_end(&mut b, &mut got)
            .await
            .expect("read");
        assert_eq!(got, [h.clone(), d.clone(), h, d].concat());
    }
}
