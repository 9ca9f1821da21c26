//! Init states saved with `torch.save` (LIBERO's `.pruned_init`, LIBERO-Plus's layout states): a
//! zip holding `<name>/data.pkl`, a pickle of one float64 NumPy array, read here without Python.
//!
//! The pickle is NumPy's `ndarray.__reduce__`: `_reconstruct(ndarray, (0,), b'b')` then `BUILD`
//! with `(version, shape, dtype('f8'), fortran_order, raw bytes)`. The bytes come as `BINBYTES`
//! (protocol 3+) or, in protocol 2, as `_codecs.encode(text, 'latin1')`. This reader runs just
//! the opcodes those pickles use and refuses anything else.

use std::io::Read;

#[derive(Debug, Clone, PartialEq)]
enum Value {
    None,
    Bool(bool),
    Int(i64),
    Text(String),
    Bytes(Vec<u8>),
    Tuple(Vec<Value>),
    Global(String),
    Call(Box<Value>, Box<Value>),
    Built(Box<Value>, Box<Value>),
    Mark,
}

fn take<'a>(data: &'a [u8], at: &mut usize, n: usize) -> Result<&'a [u8], String> {
    let s = data.get(*at..*at + n).ok_or("truncated pickle")?;
    *at += n;
    Ok(s)
}

fn le(bytes: &[u8]) -> u64 {
    bytes.iter().rev().fold(0, |v, b| (v << 8) | *b as u64)
}

fn run(data: &[u8]) -> Result<Value, String> {
    let (mut stack, mut memo): (Vec<Value>, Vec<Value>) = (Vec::new(), Vec::new());
    let mut at = 0;
    let pop = |stack: &mut Vec<Value>| stack.pop().ok_or_else(|| "pickle stack underflow".to_string());
    loop {
        let op = take(data, &mut at, 1)?[0];
        match op {
            0x80 => at += 1,                // PROTO
            0x95 => at += 8,                // FRAME
            b'.' => return pop(&mut stack), // STOP
            b'c' => {
                // GLOBAL "module\nname\n"
                let line = |at: &mut usize| -> Result<String, String> {
                    let end = data[*at..].iter().position(|&b| b == b'\n').ok_or("truncated GLOBAL")?;
                    let s = String::from_utf8_lossy(&data[*at..*at + end]).into_owned();
                    *at += end + 1;
                    Ok(s)
                };
                let (module, name) = (line(&mut at)?, line(&mut at)?);
                stack.push(Value::Global(format!("{module}.{name}")));
            }
            b'q' => {
                let i = take(data, &mut at, 1)?[0] as usize;
                put(&mut memo, i, stack.last().cloned().ok_or("BINPUT on an empty stack")?);
            }
            b'r' => {
                let i = le(take(data, &mut at, 4)?) as usize;
                put(&mut memo, i, stack.last().cloned().ok_or("LONG_BINPUT on an empty stack")?);
            }
            0x94 => memo.push(stack.last().cloned().ok_or("MEMOIZE on an empty stack")?),
            b'h' | b'j' => {
                let i =
                    if op == b'h' { take(data, &mut at, 1)?[0] as usize } else { le(take(data, &mut at, 4)?) as usize };
                stack.push(memo.get(i).cloned().ok_or("BINGET of an unknown memo entry")?);
            }
            b'K' => stack.push(Value::Int(take(data, &mut at, 1)?[0] as i64)),
            b'M' => stack.push(Value::Int(le(take(data, &mut at, 2)?) as i64)),
            b'J' => stack.push(Value::Int(le(take(data, &mut at, 4)?) as u32 as i32 as i64)),
            b'N' => stack.push(Value::None),
            0x88 | 0x89 => stack.push(Value::Bool(op == 0x88)),
            b'X' | 0x8c => {
                let n =
                    if op == b'X' { le(take(data, &mut at, 4)?) as usize } else { take(data, &mut at, 1)?[0] as usize };
                stack
                    .push(Value::Text(String::from_utf8(take(data, &mut at, n)?.to_vec()).map_err(|e| e.to_string())?));
            }
            b'B' | b'C' => {
                let n =
                    if op == b'B' { le(take(data, &mut at, 4)?) as usize } else { take(data, &mut at, 1)?[0] as usize };
                stack.push(Value::Bytes(take(data, &mut at, n)?.to_vec()));
            }
            b'(' => stack.push(Value::Mark),
            b')' => stack.push(Value::Tuple(vec![])),
            0x85..=0x87 => {
                let n = (op - 0x84) as usize;
                let items = stack.split_off(stack.len().checked_sub(n).ok_or("pickle stack underflow")?);
                stack.push(Value::Tuple(items));
            }
            b't' => {
                let mark = stack.iter().rposition(|v| *v == Value::Mark).ok_or("TUPLE without MARK")?;
                let items = stack.split_off(mark + 1);
                stack.pop();
                stack.push(Value::Tuple(items));
            }
            b'R' => {
                let args = pop(&mut stack)?;
                let f = pop(&mut stack)?;
                stack.push(Value::Call(Box::new(f), Box::new(args)));
            }
            b'b' => {
                let state = pop(&mut stack)?;
                let obj = pop(&mut stack)?;
                stack.push(Value::Built(Box::new(obj), Box::new(state)));
            }
            other => return Err(format!("unsupported pickle opcode 0x{other:02x}")),
        }
    }
}

fn put(memo: &mut Vec<Value>, i: usize, v: Value) {
    if memo.len() <= i {
        memo.resize(i + 1, Value::None);
    }
    memo[i] = v;
}

/// The raw bytes of an array's state: `BINBYTES`, or protocol 2's `_codecs.encode(text, 'latin1')`.
fn raw_bytes(v: &Value) -> Result<Vec<u8>, String> {
    match v {
        Value::Bytes(b) => Ok(b.clone()),
        Value::Call(f, args) if **f == Value::Global("_codecs.encode".into()) => match &**args {
            Value::Tuple(a) => match a.first() {
                Some(Value::Text(t)) => t
                    .chars()
                    .map(|c| u8::try_from(c as u32).map_err(|_| "a latin-1 array buffer holds a non-byte".to_string()))
                    .collect(),
                _ => Err("unexpected _codecs.encode arguments".into()),
            },
            _ => Err("unexpected _codecs.encode arguments".into()),
        },
        _ => Err("the array's data is not bytes".into()),
    }
}

/// A float64 array from a `torch.save` file: `(shape, values)` in C order.
pub fn read_torch_array(bytes: &[u8]) -> Result<(Vec<usize>, Vec<f64>), String> {
    let mut zip =
        zip::ZipArchive::new(std::io::Cursor::new(bytes)).map_err(|e| format!("not a torch.save archive: {e}"))?;
    let name = zip
        .file_names()
        .find(|n| n.ends_with("/data.pkl") || *n == "data.pkl")
        .map(str::to_string)
        .ok_or("no data.pkl in the archive")?;
    let mut pickle = Vec::new();
    zip.by_name(&name).map_err(|e| e.to_string())?.read_to_end(&mut pickle).map_err(|e| e.to_string())?;
    let Value::Built(array, state) = run(&pickle)? else { return Err("the pickle is not a NumPy array".into()) };
    if !matches!(&*array, Value::Call(f, _) if **f == Value::Global("numpy.core.multiarray._reconstruct".into()) || **f == Value::Global("numpy._core.multiarray._reconstruct".into()))
    {
        return Err("the pickle is not a NumPy array".into());
    }
    let Value::Tuple(state) = *state else { return Err("unexpected array state".into()) };
    let [_, Value::Tuple(shape), dtype, Value::Bool(fortran), data] = &state[..] else {
        return Err("unexpected array state".into());
    };
    let is_f8 = matches!(dtype, Value::Built(d, _) if matches!(&**d, Value::Call(_, a) if matches!(&**a, Value::Tuple(t) if t.first() == Some(&Value::Text("f8".into())))));
    if !is_f8 {
        return Err("expected a float64 array".into());
    }
    let shape: Vec<usize> = shape
        .iter()
        .map(|v| if let Value::Int(n) = v { Ok(*n as usize) } else { Err("bad shape".to_string()) })
        .collect::<Result<_, _>>()?;
    let raw = raw_bytes(data)?;
    let count: usize = shape.iter().product();
    if raw.len() != count * 8 {
        return Err(format!("expected {} bytes of data, found {}", count * 8, raw.len()));
    }
    let mut values: Vec<f64> = raw.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect();
    if *fortran && shape.len() == 2 {
        let (r, c) = (shape[0], shape[1]);
        values = (0..r * c).map(|i| values[(i % c) * r + i / c]).collect();
    }
    Ok((shape, values))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// A protocol-2 pickle as NumPy writes it for `np.array([[1.5, -2.0]])`, latin-1 buffer and all.
    fn protocol2(values: &[f64], shape: &[i64]) -> Vec<u8> {
        let mut p = vec![0x80, 2];
        p.extend(b"cnumpy.core.multiarray\n_reconstruct\nq\x00cnumpy\nndarray\nq\x01K\x00\x85q\x02c_codecs\nencode\nq\x03X\x01\x00\x00\x00bq\x04X\x06\x00\x00\x00latin1q\x05\x86q\x06Rq\x07\x87q\x08Rq\x09(K\x01");
        p.push(b'(');
        for s in shape {
            p.push(b'K');
            p.push(*s as u8);
        }
        p.extend(b"tcnumpy\ndtype\nq\x0bX\x02\x00\x00\x00f8\x89\x88\x87Rq\x0e(K\x03X\x01\x00\x00\x00<NNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00tb\x89h\x03");
        let text: String = values.iter().flat_map(|v| v.to_le_bytes()).map(|b| b as char).collect();
        p.push(b'X');
        p.extend((text.len() as u32).to_le_bytes());
        p.extend(text.as_bytes());
        p.extend(b"h\x05\x86Rtb.");
        p
    }

    fn torch_zip(pickle: &[u8]) -> Vec<u8> {
        let mut out = std::io::Cursor::new(Vec::new());
        let mut zip = zip::ZipWriter::new(&mut out);
        zip.start_file("state/data.pkl", zip::write::SimpleFileOptions::default()).unwrap();
        zip.write_all(pickle).unwrap();
        zip.start_file("state/version", zip::write::SimpleFileOptions::default()).unwrap();
        zip.write_all(b"3\n").unwrap();
        zip.finish().unwrap();
        out.into_inner()
    }

    #[test]
    fn reads_a_protocol_2_array() {
        // 0xe9 and 0x80 bytes become two-byte UTF-8 in the pickle text: the latin-1 path must undo it.
        let values = [1.5, -2.0, 0.1, 233.0 / 255.0, f64::from_bits(0x80e9_0000_0000_0001), 7.0];
        let (shape, got) = read_torch_array(&torch_zip(&protocol2(&values, &[2, 3]))).unwrap();
        assert_eq!(shape, [2, 3]);
        assert_eq!(
            got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            values.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        let (shape, _) = read_torch_array(&torch_zip(&protocol2(&values, &[6]))).unwrap();
        assert_eq!(shape, [6]);
    }

    #[test]
    fn refuses_what_is_not_an_array() {
        assert!(read_torch_array(b"not a zip").unwrap_err().contains("not a torch.save archive"));
        assert!(read_torch_array(&torch_zip(b"\x80\x02K\x01.")).unwrap_err().contains("not a NumPy array"));
        assert!(read_torch_array(&torch_zip(b"\x80\x02\xff")).unwrap_err().contains("unsupported pickle opcode"));
        assert!(read_torch_array(&torch_zip(&protocol2(&[1.0, 2.0], &[3]))).unwrap_err().contains("expected 24 bytes"));
    }
}
