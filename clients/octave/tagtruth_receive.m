function [packets, stats] = tagtruth_receive(port, count, timeout_s, ready_file)
% TAGTRUTH_RECEIVE  Receive tagtruth native telemetry packets (versions 1 and 2) over UDP.
%   [packets, stats] = tagtruth_receive(port, count, timeout_s) listens on UDP `port`
%   (default 47800) until `count` valid packets arrived or no datagram came for
%   `timeout_s` seconds (default 5), decoding each with tagtruth_decode. packets is a
%   cell array of structs; stats counts datagrams, accepted packets and rejections by
%   reason. The optional ready_file is created once the socket is bound.
%   GNU Octave: needs the sockets package (Debian: octave-sockets). MATLAB: udpport
%   (Instrument Control Toolbox).
  if nargin < 1 || isempty(port), port = 47800; end
  if nargin < 2 || isempty(count), count = Inf; end
  if nargin < 3 || isempty(timeout_s), timeout_s = 5; end
  stats = struct('datagrams', 0, 'accepted', 0, 'bad_length', 0, 'bad_magic', 0, ...
                 'bad_version', 0, 'bad_CRC', 0);
  packets = {};
  octave = exist('OCTAVE_VERSION', 'builtin') ~= 0;
  if octave
    pkg load sockets
    s = socket(AF_INET, SOCK_DGRAM, 0);
    bind(s, port);
    receive = @() octave_recv(s);
  else
    u = udpport('datagram', 'LocalPort', port);
    receive = @() matlab_recv(u);
  end
  if nargin >= 4 && ~isempty(ready_file)
    fclose(fopen(ready_file, 'w'));
  end
  quiet = tic;
  while stats.accepted < count
    data = receive();
    if isempty(data)
      if toc(quiet) >= timeout_s, break; end
      pause(0.0005);
      continue;
    end
    quiet = tic;
    stats.datagrams = stats.datagrams + 1;
    [p, reason] = tagtruth_decode(data);
    if isempty(p)
      field = strrep(reason, ' ', '_');
      stats.(field) = stats.(field) + 1;
      continue;
    end
    stats.accepted = stats.accepted + 1;
    packets{end + 1} = p; %#ok<AGROW>
  end
  if octave
    disconnect(s);
  else
    clear u
  end
end

function data = octave_recv(s)
  [data, n] = recv(s, 65536, MSG_DONTWAIT);
  if n <= 0, data = []; end
end

function data = matlab_recv(u)
  data = [];
  if u.NumDatagramsAvailable > 0
    d = read(u, 1, 'uint8');
    data = d.Data;
  end
end
